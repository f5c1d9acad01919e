"""What the states say about the labels, without MR-LDM: a generic
classifier, held out by interaction, and where in the state space each
label is the majority (docs/results/CALIBRATION.md, "Why the global fit collapses").

    benches/calibration/classifier.py DATA.csv LABELS.csv [--folds 5] [--seed 1] [--horizon H] [--bins-only]

Makes its own venv (target/clfvenv, scikit-learn 1.5.2 from PyPI) on first
use. Features per labelled observation: the lag's time headway to the
merger and to its leader (gap over the lag's speed, floored at 1 m/s),
the lateral offset, the merger's remaining ramp in seconds, and both
speeds; then the same six and a seventh, the lag's rate to its leader
(`(v_Lead - v_Lag) / max(v_Lag, 0.5)`, what the leader-rate extension
sees). Prints JSON: each classifier's held-out error rate and MAE (1 minus
its probability of the true label), the label prior and frequencies on the
same observations, the majority label per bin of the merger headway and
the remaining ramp, and the label shares per bin of the leader rate.
With `--horizon H` each label is paired with the features of its
interaction's sample H seconds earlier, as `mrldm calibrate --horizon`
pairs them (labels with no sample that early are left out);
`--bins-only` skips the two classifiers (seconds instead of minutes).
"""

import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
VENV = os.path.join(HERE, "..", "..", "target", "clfvenv")
PY = os.path.join(VENV, "bin", "python")
PINS = ["scikit-learn==1.5.2", "numpy==2.1.3"]

if os.path.realpath(sys.prefix) != os.path.realpath(VENV):
    if not os.path.exists(PY):
        subprocess.run([sys.executable, "-m", "venv", VENV], check=True)
        subprocess.run([PY, "-m", "pip", "install", "-q", *PINS], check=True)
    os.execv(PY, [PY, __file__, *sys.argv[1:]])

import argparse  # noqa: E402
import csv  # noqa: E402
import json  # noqa: E402
from collections import Counter, defaultdict  # noqa: E402

import numpy as np  # noqa: E402
from sklearn.ensemble import HistGradientBoostingClassifier  # noqa: E402
from sklearn.model_selection import GroupKFold  # noqa: E402

LABELS = ["do_nothing", "yield_behind", "gap_closing"]


def load(data_path, labels_path, horizon_s=0.0):
    labels = {}
    with open(labels_path) as f:
        for r in csv.DictReader(f):
            labels[(r["interaction_id"], f"{float(r['t']):.6f}")] = r["label"]
    # Every sample's features, per interaction in time order.
    rows = defaultdict(list)
    with open(data_path) as f:
        for r in csv.DictReader(f):
            v = max(float(r["lag_v"]), 1.0)
            gap_m = float(r["merger_s"]) - float(r["merger_len"]) - float(r["lag_s"])
            gap_l = (float(r["leader_s"]) - float(r["leader_len"]) - float(r["lag_s"])) if r["leader_s"] else 200.0
            ramp = (float(r["ramp_end_s"]) - float(r["merger_s"])) / max(float(r["merger_v"]), 1.0)
            dy = abs(float(r["merger_d"]) - float(r["lag_d"]))
            rate = (float(r["leader_v"]) - float(r["lag_v"])) / max(float(r["lag_v"]), 0.5) if r["leader_s"] else 0.0
            features = [gap_m / v, gap_l / v, dy, ramp, float(r["lag_v"]), float(r["merger_v"]), rate]
            rows[r["interaction_id"]].append((float(r["t"]), features))
    x, y, groups = [], [], []
    for iid, samples in rows.items():
        dt = samples[1][0] - samples[0][0] if len(samples) > 1 else 0.0
        m = int(round(horizon_s / dt)) if horizon_s > 0 and dt > 0 else 0
        for k, (t, _) in enumerate(samples):
            lab = labels.get((iid, f"{t:.6f}"))
            if lab is None or k < m:
                continue
            x.append(samples[k - m][1])
            y.append(LABELS.index(lab))
            groups.append(iid)
    return np.array(x), np.array(y), np.array(groups)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("data")
    ap.add_argument("labels")
    ap.add_argument("--folds", type=int, default=5)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--horizon", type=float, default=0.0)
    ap.add_argument("--bins-only", action="store_true")
    a = ap.parse_args()
    x, y, groups = load(a.data, a.labels, a.horizon)
    n = len(y)
    shares = np.bincount(y, minlength=3) / n
    prior = 1.0 - shares.max()
    freq = float(sum(shares[k] * (1 - shares[k]) for k in range(3)))

    def held_out(features):
        wrong, mae = 0, 0.0
        for train, test in GroupKFold(n_splits=a.folds).split(features, y, groups):
            clf = HistGradientBoostingClassifier(random_state=a.seed, max_iter=200)
            clf.fit(features[train], y[train])
            proba = np.zeros((len(test), 3))
            proba[:, clf.classes_] = clf.predict_proba(features[test])
            wrong += int((proba.argmax(axis=1) != y[test]).sum())
            mae += float((1.0 - proba[np.arange(len(test)), y[test]]).sum())
        return {"model": "HistGradientBoostingClassifier", "folds": a.folds, "features": features.shape[1],
                "held_out_error_rate": wrong / n, "held_out_mae": mae / n}

    six, seven = (None, None) if a.bins_only else (held_out(x[:, :6]), held_out(x))
    # The label shares per bin of the leader rate, and the error of the
    # majority label per bin.
    eb = [-np.inf, -0.3, -0.2, -0.1, -0.05, 0.05, 0.1, 0.2, 0.3, np.inf]
    by_rate = defaultdict(Counter)
    for xi, yi in zip(x, y, strict=False):
        by_rate[int(np.searchsorted(eb, xi[6], side="right")) - 1][LABELS[yi]] += 1
    rate_table = [{"leader_rate": [eb[k], eb[k + 1]], "observations": sum(c.values()),
                   "shares": {label: c[label] / sum(c.values()) for label in LABELS}} for k, c in sorted(by_rate.items())]
    rate_majority_error = sum(sum(c.values()) - c.most_common(1)[0][1] for c in by_rate.values()) / n
    # The majority label per bin of merger headway (s) and remaining ramp (s).
    hb = [-np.inf, -1.0, 0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 5.0, np.inf]
    rb = [-np.inf, 2.0, 4.0, 8.0, 16.0, np.inf]
    cells = defaultdict(Counter)
    for xi, yi in zip(x, y, strict=False):
        i = int(np.searchsorted(hb, xi[0], side="right")) - 1
        j = int(np.searchsorted(rb, xi[3], side="right")) - 1
        cells[(i, j)][LABELS[yi]] += 1
    table = []
    for (i, j), c in sorted(cells.items()):
        total = sum(c.values())
        label, count = c.most_common(1)[0]
        table.append({"headway_s": [hb[i], hb[i + 1]], "ramp_s": [rb[j], rb[j + 1]], "observations": total,
                      "majority": label, "share": count / total})
    not_dn = sum(t["observations"] for t in table if t["majority"] != "do_nothing")
    print(json.dumps({
        "horizon_s": a.horizon,
        "observations": n,
        "interactions": len(set(groups)),
        "shares": dict(zip(LABELS, shares.tolist(), strict=False)),
        "label_prior_mae": prior,
        "label_frequencies_mae": freq,
        "classifier": six,
        "classifier_with_leader_rate": seven,
        "leader_rate_bins": rate_table,
        "leader_rate_bins_majority_error": rate_majority_error,
        "observations_in_bins_with_another_majority": not_dn / n,
        "bins": table,
    }, indent=1, default=float))


if __name__ == "__main__":
    main()
