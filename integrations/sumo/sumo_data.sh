#!/usr/bin/env bash
# A few thousand SUMO merges with heterogeneous drivers as calibration data
# (docs/CALIBRATION.md, "Data from SUMO"): two networks, three demand levels,
# three seeds, SUMO's own merging, 20 simulated minutes each, then one file.
#
#   integrations/sumo/sumo_data.sh out/sumo-data      # -> out/sumo-data/all.csv
#   SEEDS="1 2 3 4 5 6 7 8 9" integrations/sumo/sumo_data.sh out/big   # about 10,000 interactions
#
# Needs the venv of docs/SUMO.md (python with mrldm_sumo and eclipse-sumo).
set -euo pipefail
out=${1:-out/sumo-data}
py=${PYTHON:-python}
mkdir -p "$out"
for net in ramp2 ramp3; do
  for scale in 0.8 1.0 1.3; do
    "$py" -m mrldm_sumo example "$net" "$out/$net-$scale" --demand-scale "$scale" >/dev/null
    for seed in ${SEEDS:-1 2 3}; do
      "$py" -m mrldm_sumo export "$out/$net-$scale/$net.sumocfg" --sumo-only --seed "$seed" --steps 12000 \
        --out "$out/run-$net-$scale-$seed.csv"
    done
  done
done
# One file; each run's interaction ids prefixed with the run, so they stay unique.
"$py" - "$out" <<'PY'
import csv, glob, os, sys
out = sys.argv[1]
n, ids = 0, set()
with open(os.path.join(out, "all.csv"), "w", newline="") as f:
    w = csv.writer(f)
    for k, path in enumerate(sorted(glob.glob(os.path.join(out, "run-*.csv")))):
        run = os.path.basename(path)[len("run-"):-len(".csv")]
        rows = list(csv.reader(open(path)))
        if k == 0:
            w.writerow(rows[0])
        for r in rows[1:]:
            r[0] = f"{run}:{r[0]}"
            ids.add(r[0])
            w.writerow(r)
            n += 1
print(f"{len(ids)} interactions, {n} rows -> {os.path.join(out, 'all.csv')}")
PY
