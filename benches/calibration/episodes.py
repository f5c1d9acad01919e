#!/usr/bin/env python3
"""How long a lag holds each decision, and how much of it the labels see
(docs/results/CALIBRATION.md, "What the labels see of the decisions").

    benches/calibration/episodes.py DATA.csv DECISIONS.csv LABELS.csv

DATA.csv from `mrldm data synth`, DECISIONS.csv its `--decisions`, LABELS.csv
from `mrldm data label`. An episode is a run of samples whose decisions should leave
one label: yield ahead and block together (both should leave gap_closing),
yield behind, do nothing. For each decision, the episodes it is part of
are binned by length (under 2 s, 2-4 s, 4-6 s, 6 s or more) with its
samples in them and the share of those that carry its label; then what
came before its episodes (the decision just before, `start` at the
interaction's first sample).
Standard library only.
"""

import csv
import sys
from collections import defaultdict

BINS = ["< 2 s", "2-4 s", "4-6 s", ">= 6 s"]


def expected(decision):
    return "gap_closing" if decision in ("yield_ahead", "block") else decision


def main():
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    data, decisions, labels = sys.argv[1:]
    rows = defaultdict(list)
    with open(data) as f:
        for r in csv.DictReader(f):
            rows[r["interaction_id"]].append(r)
    with open(decisions) as f:
        dec = {(r["interaction_id"], r["t"]): r["decision"] for r in csv.DictReader(f)}
    with open(labels) as f:
        lab = {(r["interaction_id"], r["t"]): r["label"] for r in csv.DictReader(f)}
    # decision -> bin -> [episodes, samples, samples with its label]
    table = defaultdict(lambda: [[0, 0, 0] for _ in BINS])
    before = defaultdict(lambda: defaultdict(int))  # decision -> before -> samples
    for iid, samples in rows.items():
        keyed = [(dec.get((iid, r["t"]), ""), lab.get((iid, r["t"])), r) for r in samples]
        keyed = [k for k in keyed if k[1] is not None]
        start = 0
        while start < len(keyed):
            kind = expected(keyed[start][0]) if keyed[start][0] else ""
            end = start
            while end + 1 < len(keyed) and (expected(keyed[end + 1][0]) if keyed[end + 1][0] else "") == kind:
                end += 1
            run = keyed[start:end + 1]
            if kind:
                t0, t1 = float(run[0][2]["t"]), float(run[-1][2]["t"])
                dt = (t1 - t0) / (len(run) - 1) if len(run) > 1 else 0.1
                b = min(int((t1 - t0 + dt) // 2.0), 3)
                prior = keyed[start - 1][0] if start > 0 else "start"
                for d in {d for d, _, _ in run}:
                    mine = [lb for dd, lb, _ in run if dd == d]
                    cell = table[d][b]
                    cell[0] += 1
                    cell[1] += len(mine)
                    cell[2] += sum(1 for lb in mine if lb == expected(d))
                    before[d][prior or "none"] += len(mine)
            start = end + 1
    for d in sorted(table):
        n = sum(before[d].values())
        came = ", ".join(f"{k} {100 * v / n:.0f} %" for k, v in sorted(before[d].items(), key=lambda kv: -kv[1]))
        print(f"{d}: {n} samples; before its episodes: {came}")
        for name, (episodes, samples, agree) in zip(BINS, table[d], strict=False):
            if episodes:
                print(f"  episodes {name:6} {episodes:5} with {samples:7} of its samples, {100 * agree / samples:5.1f} % its label")


if __name__ == "__main__":
    main()
