#!/usr/bin/env bash
# The population closed loop (docs/DATA.md, "Populations"): calibrate a
# population on SUMO merges, drive the same scenarios with it through the
# SUMO host, label the simulated lags the same way, and compare label shares
# and the time-gap change (a picture of both: OUT_DIR/population_loop.png).
#
#   benches/calibration/population_loop.sh DATA_DIR OUT_DIR
#
# DATA_DIR is the output of hosts/sumo/sumo_data.sh (all.csv, the scenarios,
# the runs). Needs the venv of docs/SUMO.md and a release build of mrldm.
# LOSS=log-loss fits each lag by the log-likelihood instead of the MAE
# (mrldm calibrate --loss).
set -euo pipefail
data=$1
out=$2
py=${PYTHON:-python}
mrldm=${MRLDM_BIN:-target/release/mrldm}
mkdir -p "$out"
"$mrldm" label "$data/all.csv" --out "$out/data_labels.csv" >/dev/null
"$mrldm" calibrate "$data/all.csv" --labels "$out/data_labels.csv" --per-lag --starts 2 --max-iters 100 \
  --loss "${LOSS:-mae}" --out "$out/lags.csv" >/dev/null
for net in ramp2 ramp3; do
  for seed in 1 2 3; do
    "$py" -m mrldm_sumo export "$data/$net-1.0/$net.sumocfg" --config "$out/lags.population.toml" \
      --profile population --seed "$seed" --steps 12000 --deadline-ms 20 --out "$out/sim-$net-$seed.csv" | tail -1
  done
done
"$py" - "$data" "$out" <<'PY'
import csv, glob, os, subprocess, sys
data, out = sys.argv[1], sys.argv[2]
def merge(paths, dest):
    with open(dest, "w", newline="") as f:
        w = csv.writer(f)
        for k, path in enumerate(sorted(paths)):
            rows = list(csv.reader(open(path)))
            if k == 0:
                w.writerow(rows[0])
            tag = os.path.basename(path)[:-4]
            for r in rows[1:]:
                r[0] = f"{tag}:{r[0]}"
                w.writerow(r)
merge(glob.glob(os.path.join(out, "sim-*.csv")), os.path.join(out, "sim_all.csv"))
# The data of the same scenarios (demand 1.0) and all of it.
merge(glob.glob(os.path.join(data, "run-*-1.0-*.csv")), os.path.join(out, "data_same.csv"))
PY
for f in data_same sim_all; do
  "$mrldm" label "$out/$f.csv" --out "$out/${f}_labels.csv" | sed "s/^/$f: /"
done
# The picture: shares side by side and the time-gap-change histograms.
"$py" "$(dirname "$0")/loop_plot.py" "$out/data_same.csv" "$out/data_same_labels.csv" \
  "$out/sim_all.csv" "$out/sim_all_labels.csv" "$out/population_loop.png"
