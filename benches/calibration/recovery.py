"""Does a calibration give back the parameters that generated its data?
(docs/results/CALIBRATION.md, "Recovering a generating set").

    benches/calibration/recovery.py GEN.toml OUT_DIR [--interactions 400] [--seed 5] [--noise 0.05]
        [--scoring each-sample|held-window]

Synthesises interactions of the parameter set GEN.toml in ramp scenes with
the target closing (`mrldm data synth`), labels them twice (the paper's rule,
and the generating decisions with `mrldm data label --from-decisions`), scores
the generating set on both, calibrates globally on each with the paper's
MAE and with the log-likelihood (`--loss log-loss`), and profiles the
log-likelihood along each parameter around the generating set on the
decision labels (the others held at their generating values). A
parameter whose profile rises by more than 0.05 above the generating
set's log-likelihood on both sides of its value is `identified`, on one
side `bounded below` or `bounded above`, on neither `not identified`.
`--scoring` is passed to every `mrldm calibrate evaluate` and `mrldm calibrate global`.
GEN.toml's other MR-LDM fields (`window_s`, `beta`, ...) go with every
evaluation; the calibrations start from the defaults with those fields.
Prints a JSON summary. Uses `mrldm` from target/release (build it first, `cargo build --release --features calibrate`)
or $MRLDM; standard library only.
"""

import argparse
import json
import os
import subprocess
import tomllib

HERE = os.path.dirname(os.path.abspath(__file__))
MRLDM = os.environ.get("MRLDM", os.path.join(HERE, "..", "..", "target", "release", "mrldm"))
NAMES = ["phi1", "phi2", "phi3", "phi4", "phi5", "phi6", "phi7", "phi8", "tau"]
BOUNDS = {n: (1.01, 6.0) for n in NAMES} | {"phi6": (-0.5, 1.0), "tau": (0.0, 6.0)}
# How far the log-likelihood must rise above the generating set's for a
# side of a parameter's profile to count as telling values apart.
RISE = 0.05


def run(*args):
    return subprocess.run([MRLDM, *args], check=True, capture_output=True, text=True).stdout


def write_params(params, out):
    with open(out, "w") as f:
        f.write("".join(f"{k} = {json.dumps(v)}\n" for k, v in params.items()))


def evaluate(params, data, labels, out, scoring):
    write_params(params, out)
    return json.loads(run("calibrate", "evaluate", "--params", out, data, "--labels", labels, "--scoring", scoring))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("gen")
    ap.add_argument("out")
    ap.add_argument("--interactions", type=int, default=400)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--noise", type=float, default=0.05)
    ap.add_argument("--scoring", default="each-sample", choices=["each-sample", "held-window"])
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    p = lambda name: os.path.join(a.out, name)  # noqa: E731
    with open(a.gen, "rb") as f:
        table = tomllib.load(f)
    gen = {k: v for k, v in table.items() if k in NAMES}
    # What the calibration does not search (the window, beta): as generated.
    fixed = {k: v for k, v in table.items() if k not in NAMES}
    write_params(fixed, p("start.toml"))
    ev = lambda params, labels, out: evaluate(fixed | params, p("data.csv"), p(f"{labels}.csv"), out, a.scoring)  # noqa: E731
    run("data", "synth", "--params", a.gen, "--scenes", "ramp", "--closing", "target", "--noise", str(a.noise),
        "--interactions", str(a.interactions), "--seed", str(a.seed), "--out", p("data.csv"),
        "--decisions", p("decisions.csv"))
    run("data", "label", p("data.csv"), "--out", p("rule.csv"), "--decisions", p("decisions.csv"))
    run("data", "label", p("data.csv"), "--out", p("decided.csv"), "--decisions", p("decisions.csv"), "--from-decisions")
    summary = {"generating": gen | fixed, "interactions": a.interactions, "seed": a.seed, "noise": a.noise,
               "scoring": a.scoring}
    for labels in ["rule", "decided"]:
        g = ev(gen, labels, p("gen-params.toml"))
        entry = {"observations": g["observations"], "label_shares": g["baselines"]["frequencies"],
                 "prior_mae": g["baselines"]["prior_mae"],
                 "generating_set": {"mae": g["mae"], "log_loss": g["log_loss"]}}
        for loss in ["mae", "log-loss"]:
            out = p(f"fit-{labels}-{loss}.toml")
            run("calibrate", "global", p("data.csv"), "--labels", p(f"{labels}.csv"), "--seed", "1",
                "--loss", loss, "--params", p("start.toml"), "--scoring", a.scoring, "--out", out)
            with open(out.replace(".toml", ".json")) as f:
                c = json.load(f)
            entry[f"fit_{loss}"] = {"mae": c["mae"], "log_loss": c["log_loss"], "time_s": c["time_s"],
                                    "params": {n: c["params"][n] for n in NAMES}}
        summary[labels] = entry
    # The log-likelihood profile along each parameter on the decision labels.
    base = summary["decided"]["generating_set"]["log_loss"]
    profile = {}
    for n in NAMES:
        lo, hi = BOUNDS[n]
        xs = sorted({lo + (hi - lo) * k / 12 for k in range(13)} | {gen[n]})
        ll = [ev(gen | {n: x}, "decided", p("profile.toml"))["log_loss"] for x in xs]
        rise = [v - base for v in ll]
        below = any(r > RISE for x, r in zip(xs, rise, strict=False) if x < gen[n])
        above = any(r > RISE for x, r in zip(xs, rise, strict=False) if x > gen[n])
        verdict = {(True, True): "identified", (True, False): "bounded below",
                   (False, True): "bounded above", (False, False): "not identified"}[(below, above)]
        profile[n] = {"values": xs, "log_loss_minus_generating": rise, "verdict": verdict}
    summary["profile"] = profile
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
