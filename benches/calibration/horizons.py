"""How much of each model's gain over the label prior survives when the
labels are scored from earlier states (docs/results/CALIBRATION.md,
"Horizons").

    benches/calibration/horizons.py DATA_DIR OUT_DIR [--horizons 0,1,2,3] [--test-seed 3]

DATA_DIR is what `integrations/sumo/sumo_data.sh` writes (all.csv, interaction
ids `run-<net>-<scale>-<seed>:<id>`) with `labels.csv` from `mrldm data
label`. The interactions of seed --test-seed are held out; the others
train. For each horizon H: `mrldm calibrate global --horizon H` on the
training set for the paper's MR-LDM, both extensions and RGLC, then
`mrldm calibrate evaluate --horizon H` on the held-out set, beside the
held-out label prior at the same H and the leader rate `r` binned alone
(`classifier.py --bins-only`, its bins' majority on the held-out set).
Prints a Markdown table and writes OUT_DIR/horizons.json. MRLDM_BIN
names the binary (default target/release/mrldm, built with `--features calibrate`).
"""

import argparse
import csv
import json
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
MRLDM = os.environ.get("MRLDM_BIN", os.path.join(HERE, "..", "..", "target", "release", "mrldm"))
MODELS = [
    ("MR-LDM, the paper's payoffs", []),
    ("MR-LDM + ramp yield", ["--extension", "ramp-yield"]),
    ("MR-LDM + leader rate", ["--extension", "leader-rate"]),
    ("RGLC", ["--rglc"]),
]


def run(*args):
    return subprocess.run([MRLDM, *args], check=True, capture_output=True, text=True).stdout


def split(data_dir, out, test_seed):
    """Writes train/test data and labels by the run's seed."""
    paths = {}
    for name in ["all.csv", "labels.csv"]:
        with open(os.path.join(data_dir, name)) as f:
            rows = list(csv.reader(f))
        for part in ["train", "test"]:
            path = os.path.join(out, f"{part}-{name}")
            with open(path, "w", newline="") as g:
                w = csv.writer(g)
                w.writerow(rows[0])
                for r in rows[1:]:
                    seed = r[0].split(":")[0].rsplit("-", 1)[1]
                    if (seed == str(test_seed)) == (part == "test"):
                        w.writerow(r)
            paths[(part, name)] = path
    return paths


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("data_dir")
    ap.add_argument("out")
    ap.add_argument("--horizons", default="0,1,2,3")
    ap.add_argument("--test-seed", type=int, default=3)
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    p = split(a.data_dir, a.out, a.test_seed)
    train, train_labels = p[("train", "all.csv")], p[("train", "labels.csv")]
    test, test_labels = p[("test", "all.csv")], p[("test", "labels.csv")]
    results = []
    for h in a.horizons.split(","):
        row = {"horizon_s": float(h), "models": {}}
        bins = json.loads(subprocess.run(
            [sys.executable, os.path.join(HERE, "classifier.py"), test, test_labels, "--horizon", h, "--bins-only"],
            check=True, capture_output=True, text=True).stdout)
        row["leader_rate_bins_gain"] = bins["label_prior_mae"] - bins["leader_rate_bins_majority_error"]
        for name, extra in MODELS:
            toml = os.path.join(a.out, f"fit-{h}-{len(row['models'])}.toml")
            fit = json.loads(run("calibrate", "global", train, "--labels", train_labels, "--horizon", h,
                                 *extra, "--out", toml))
            params = ["--rglc"] if "--rglc" in extra else []
            held = json.loads(run("calibrate", "evaluate", test, "--labels", test_labels, "--horizon", h,
                                  "--params", toml, *params))
            row["prior_mae"] = held["baselines"]["prior_mae"]
            row["observations"] = held["observations"]
            row["models"][name] = {"train_mae": fit["mae"], "held_out_mae": held["mae"],
                                   "gain": held["baselines"]["prior_mae"] - held["mae"], "time_s": fit["time_s"]}
        results.append(row)
        print(json.dumps(row), file=sys.stderr)
    with open(os.path.join(a.out, "horizons.json"), "w") as f:
        json.dump(results, f, indent=1)
    names = [n for n, _ in MODELS]
    print("| H (s) | held-out observations | label prior MAE | " + " | ".join(f"{n}: gain" for n in names)
          + " | `r` binned alone: gain |")
    print("| --- | ---: | ---: | " + " | ".join("---:" for _ in names) + " | ---: |")
    for r in results:
        gains = " | ".join(f"{r['models'][n]['gain']:+.4f}" for n in names)
        print(f"| {r['horizon_s']:g} | {r['observations']} | {r['prior_mae']:.4f} | {gains} | "
              f"{r['leader_rate_bins_gain']:+.4f} |")


if __name__ == "__main__":
    main()
