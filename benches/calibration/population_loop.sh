#!/usr/bin/env bash
# The population closed loop (docs/CALIBRATION.md, "Populations"): calibrate a
# population on SUMO merges, drive the same scenarios with it through the
# SUMO host, label the simulated lags the same way, and compare label shares
# and the time-gap change (a picture of both: OUT_DIR/population_loop.png).
#
#   benches/calibration/population_loop.sh DATA_DIR OUT_DIR
#
# It runs target/release/mrldm (or $MRLDM_BIN), built with
# `cargo build --release --features calibrate`.
#
# DATA_DIR is the output of integrations/sumo/sumo_data.sh (all.csv, the scenarios,
# the runs). Needs the venv of docs/SUMO.md and a release build of mrldm.
# The simulated lags' decisions are kept too: OUT_DIR/sim_label_model.toml
# is what labels each decision left in the loop (mrldm data label --label-model).
#
# Environment, all optional:
#   LOSS=log-loss        fit each lag by the log-likelihood (mrldm calibrate per-lag --loss)
#   LABEL_MODEL=FILE     ... through this label model (--label-model; needs LOSS=log-loss)
#   SHRINK=W START=FILE  shrink each lag's fit towards START's parameters (--shrink, --params)
#   PROFILE=NAME         no calibration: drive every lag with this profile
#   CONFIG=FILE          ... of this configuration (else a built-in profile)
#   SEEDS="1 2 3"        the SUMO seeds driven, and the data's runs compared (demand 1.0, these seeds)
#   SPEED_MODE=N         SUMO speed mode of the commanded lags (mrldm_sumo --speed-mode; 30: no safe-speed check)
#   COMPARE=DIR          compare with the runs of this data directory instead of DATA_DIR's
#                        (e.g. seeds DATA_DIR's calibration never saw)
set -euo pipefail
data=$1
out=$2
py=${PYTHON:-python}
mrldm=${MRLDM_BIN:-target/release/mrldm}
mkdir -p "$out"
"$mrldm" data label "$data/all.csv" --out "$out/data_labels.csv" >/dev/null
if [ -n "${PROFILE:-}" ]; then
  config=${CONFIG:-}
  profile=$PROFILE
else
  extra=()
  [ -n "${LABEL_MODEL:-}" ] && extra+=(--label-model "$LABEL_MODEL")
  [ -n "${SHRINK:-}" ] && extra+=(--shrink "$SHRINK")
  [ -n "${START:-}" ] && extra+=(--params "$START")
  "$mrldm" calibrate per-lag "$data/all.csv" --labels "$out/data_labels.csv" --starts 2 --max-iters 100 \
    --loss "${LOSS:-mae}" "${extra[@]}" --out "$out/lags.csv" >/dev/null
  config=$out/lags.population.toml
  profile=population
fi
rm -f "$out"/sim-*.csv "$out"/dec-*.csv
for net in ramp2 ramp3; do
  for seed in ${SEEDS:-1 2 3}; do
    "$py" -m mrldm_sumo export "$data/$net-1.0/$net.sumocfg" ${config:+--config "$config"} \
      --profile "$profile" --seed "$seed" --steps 12000 --deadline-ms 20 ${SPEED_MODE:+--speed-mode "$SPEED_MODE"} \
      --out "$out/sim-$net-$seed.csv" --decisions "$out/dec-$net-$seed.csv" | tail -1
  done
done
"$py" - "${COMPARE:-$data}" "$out" ${SEEDS:-1 2 3} <<'PY'
import csv, glob, os, sys
data, out, seeds = sys.argv[1], sys.argv[2], sys.argv[3:]
def merge(paths, dest, tag_of):
    with open(dest, "w", newline="") as f:
        w = csv.writer(f)
        for k, path in enumerate(sorted(paths)):
            rows = list(csv.reader(open(path)))
            if k == 0:
                w.writerow(rows[0])
            tag = tag_of(os.path.basename(path)[:-4])
            for r in rows[1:]:
                r[0] = f"{tag}:{r[0]}"
                w.writerow(r)
merge(glob.glob(os.path.join(out, "sim-*.csv")), os.path.join(out, "sim_all.csv"), lambda n: n)
# The decisions with the same interaction ids as the simulated data.
merge(glob.glob(os.path.join(out, "dec-*.csv")), os.path.join(out, "sim_decisions.csv"), lambda n: "sim-" + n[4:])
# SUMO's own runs of the same scenarios (demand 1.0) and seeds.
same = [p for s in seeds for p in glob.glob(os.path.join(data, f"run-*-1.0-{s}.csv"))]
if not same:
    sys.exit(f"no run-*-1.0-SEED.csv for seeds {' '.join(seeds)} in {data}")
merge(same, os.path.join(out, "data_same.csv"), lambda n: n)
PY
"$mrldm" data label "$out/data_same.csv" --out "$out/data_same_labels.csv" | sed "s/^/data_same: /"
"$mrldm" data label "$out/sim_all.csv" --out "$out/sim_all_labels.csv" --decisions "$out/sim_decisions.csv" \
  --label-model "$out/sim_label_model.toml" | sed "s/^/sim_all: /"
# The picture: shares side by side and the time-gap-change histograms.
"$py" "$(dirname "$0")/loop_plot.py" "$out/data_same.csv" "$out/data_same_labels.csv" \
  "$out/sim_all.csv" "$out/sim_all_labels.csv" "$out/population_loop.png"
