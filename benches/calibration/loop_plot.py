"""The population closed loop's picture (docs/CALIBRATION.md, "Populations"):
label shares side by side, and the histograms of the lags' time-gap change,
for SUMO's own merging and for SUMO with the population's lags.

    python loop_plot.py DATA.csv DATA_LABELS.csv SIM.csv SIM_LABELS.csv OUT.png

The time-gap change of an interaction is its lag's time gap to its leader
(bumper to bumper, over the lag's speed floored at 0.5 m/s, as the labels
use it) at its last sample minus at its first; interactions without a leader
throughout are left out. Prints the shares and the change's quartiles as JSON.
"""

import csv
import json
import sys
from collections import Counter

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

LABELS = ["do_nothing", "gap_closing", "yield_behind"]


def shares(path):
    c = Counter(row["label"] for row in csv.DictReader(open(path)))
    n = sum(c.values())
    return {k: 100.0 * c[k] / n for k in LABELS}, n


def gap_changes(path):
    first, last = {}, {}
    for row in csv.DictReader(open(path)):
        if not row["leader_s"]:
            continue
        gap = (float(row["leader_s"]) - float(row["leader_len"]) - float(row["lag_s"])) / max(float(row["lag_v"]), 0.5)
        first.setdefault(row["interaction_id"], gap)
        last[row["interaction_id"]] = gap
    return [last[k] - first[k] for k in first]


def quartiles(xs):
    xs = sorted(xs)
    return [xs[int(q * (len(xs) - 1))] for q in (0.25, 0.5, 0.75)]


def main():
    data, data_labels, sim, sim_labels, out = sys.argv[1:6]
    (ds, dn), (ss, sn) = shares(data_labels), shares(sim_labels)
    dg, sg = gap_changes(data), gap_changes(sim)
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    x = range(len(LABELS))
    a.bar([i - 0.2 for i in x], [ds[k] for k in LABELS], 0.4, label=f"SUMO's drivers ({dn} samples)")
    a.bar([i + 0.2 for i in x], [ss[k] for k in LABELS], 0.4, label=f"population lags ({sn} samples)")
    a.set_xticks(list(x), [k.replace("_", " ") for k in LABELS])
    a.set_ylabel("share of labelled samples, %")
    a.legend()
    a.set_title("label shares")
    bins = [i * 0.25 - 6.0 for i in range(49)]

    def clip(xs):
        return [min(max(v, -6.0), 6.0) for v in xs]

    b.hist(clip(dg), bins=bins, alpha=0.6, density=True, label=f"SUMO's drivers ({len(dg)} lags)")
    b.hist(clip(sg), bins=bins, alpha=0.6, density=True, label=f"population lags ({len(sg)} lags)")
    b.set_xlabel("time-gap change over the interaction, s (clipped to +-6)")
    b.set_ylabel("density")
    b.legend()
    b.set_title("time-gap change")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(json.dumps(dict(data_shares=ds, sim_shares=ss, data_gap_change_quartiles=quartiles(dg),
                          sim_gap_change_quartiles=quartiles(sg), data_lags=len(dg), sim_lags=len(sg))))


if __name__ == "__main__":
    main()
