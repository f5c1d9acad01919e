#!/usr/bin/env python3
"""Where the merger starts relative to its lag (docs/results/CALIBRATION.md, "What the
labels see of the decisions").

    benches/calibration/starts.py DATA.csv

DATA.csv in the interaction format of docs/CALIBRATION.md (`mrldm data synth`, `mrldm
extract`, the SUMO exporter). At each interaction's first sample: how far
the merger's front is ahead of the lag's (m), and how many interactions
start with the merger's front ahead of the lag's, of which how many with
the two overlapping (the merger's rear behind the lag's front).
Standard library only.
"""

import csv
import sys


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    first = {}
    with open(sys.argv[1], newline="") as f:
        for row in csv.DictReader(f):
            first.setdefault(row["interaction_id"], row)
    if not first:
        sys.exit(f"{sys.argv[1]}: no interactions")
    ahead = []
    overlapping = 0
    for row in first.values():
        rel = float(row["merger_s"]) - float(row["lag_s"])
        ahead.append(rel)
        if 0.0 <= rel < float(row["merger_len"]):
            overlapping += 1
    ahead.sort()
    n = len(ahead)
    in_front = sum(1 for x in ahead if x >= 0.0)

    def quartile(q):
        return ahead[min(n - 1, int(q * n))]

    print(f"{n} interactions; the merger's front ahead of the lag's at the start in {in_front} "
          f"({100.0 * in_front / n:.1f} %), {overlapping} of them overlapping the lag")
    print(f"merger front - lag front at the start, m: min {ahead[0]:.2f}, quartiles "
          f"{quartile(0.25):.1f} / {quartile(0.5):.1f} / {quartile(0.75):.1f}, max {ahead[-1]:.1f}")


if __name__ == "__main__":
    main()
