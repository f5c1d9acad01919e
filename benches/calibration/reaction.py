#!/usr/bin/env python3
"""How the lags react to their mergers: the lags' mean acceleration by
where the merger is (docs/results/CALIBRATION.md, "Populations, closed loop").

    benches/calibration/reaction.py DATA.csv [DATA2.csv ...]

DATA.csv in the interaction format of docs/CALIBRATION.md (the SUMO exporter's
runs, `mrldm data synth`, `mrldm data extract`). A lag's acceleration at a sample is
its speed change to the next sample of the interaction over the time
between them. The samples are binned by how far the merger's front is
ahead of the lag's (20-m bins, 100 m and more together) and by whether the
merger is still on its ramp (lateral distance to the lag 2 m or more) or
in the lag's lane (under 2 m). Prints, per file and bin, the samples and
the mean acceleration (m/s^2). Standard library only.
"""

import csv
import sys
from collections import defaultdict


def bins(path):
    acc = defaultdict(lambda: [0, 0.0])
    prev = None
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            if prev is not None and prev["interaction_id"] == r["interaction_id"]:
                dt = float(r["t"]) - float(prev["t"])
                a = (float(r["lag_v"]) - float(prev["lag_v"])) / dt
                ahead = float(prev["merger_s"]) - float(prev["lag_s"])
                lateral = abs(float(prev["merger_d"]) - float(prev["lag_d"]))
                key = ("in lane" if lateral < 2.0 else "on ramp", min(int(ahead // 20) * 20, 100))
                acc[key][0] += 1
                acc[key][1] += a
            prev = r
    return acc


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    for path in sys.argv[1:]:
        acc = bins(path)
        print(path)
        for where in ("on ramp", "in lane"):
            cells = []
            for lo in sorted(k[1] for k in acc if k[0] == where):
                n, total = acc[(where, lo)]
                span = f"{lo}+ m" if lo >= 100 else f"{lo}-{lo + 20} m"
                cells.append(f"{span}: {total / n:+.2f} ({n})")
            print(f"  merger {where}: " + ", ".join(cells))


if __name__ == "__main__":
    main()
