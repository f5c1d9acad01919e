#!/usr/bin/env python3
"""What SUMO made of the lags' commanded accelerations (docs/results/CALIBRATION.md,
"Populations, closed loop").

    benches/calibration/commands.py RUN_DIR

RUN_DIR is the --out of `python -m mrldm_sumo run`: controlled.csv (each
lag's commanded acceleration per step) and zone.csv (every vehicle's speed
per step). The realised acceleration of a step is the speed change to the
next step over the step. Prints the mean commanded and realised
accelerations, and how many positive and negative commands were realised
at least 0.1 m/s^2 lower (SUMO caps the speed at what is safe behind the
leader), and the hardest commands (how many at 8 m/s^2 or harder).
Standard library only.
"""

import csv
import os
import sys


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    run = sys.argv[1]
    speed = {}
    times = set()
    with open(os.path.join(run, "zone.csv")) as f:
        for r in csv.DictReader(f):
            t = round(float(r["t"]), 6)
            times.add(t)
            speed[(t, r["vehicle"])] = float(r["v"])
    steps = sorted(times)
    following = dict(zip(steps, steps[1:], strict=False))
    n = commanded = realised = 0.0
    counts = {"positive": [0, 0], "negative": [0, 0]}
    hardest, harsh = 0.0, 0
    with open(os.path.join(run, "controlled.csv")) as f:
        for r in csv.DictReader(f):
            t = round(float(r["t"]), 6)
            nxt = following.get(t)
            if nxt is None or (nxt, r["vehicle"]) not in speed:
                continue
            a = float(r["accel"])
            got = (speed[(nxt, r["vehicle"])] - float(r["v"])) / (nxt - t)
            n += 1
            commanded += a
            realised += got
            c = counts["positive" if a > 0 else "negative"]
            c[0] += 1
            c[1] += got < a - 0.1
            hardest = min(hardest, a)
            harsh += a <= -8.0
    if not n:
        sys.exit(f"no lag command with a next step in {run}")
    print(f"{int(n)} lag steps: mean commanded {commanded / n:+.3f} m/s^2, realised {realised / n:+.3f} m/s^2")
    for sign, (k, low) in counts.items():
        if k:
            print(f"  {sign} commands: {k}, realised at least 0.1 m/s^2 lower: {low} ({100 * low / k:.1f} %)")
    print(f"  hardest command {hardest:+.2f} m/s^2; {harsh} at -8 m/s^2 or harder")


if __name__ == "__main__":
    main()
