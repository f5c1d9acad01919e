"""``python -m mrldm_sumo``: SUMO drives the scene, mrldm drives the lags.

    python -m mrldm_sumo example ramp2 out/ramp2          # an on-ramp scenario to start from
    python -m mrldm_sumo run out/ramp2/ramp2.sumocfg --out out/run --profile polite
    python -m mrldm_sumo compare out/ramp2/ramp2.sumocfg --out out/compare
    python -m mrldm_sumo export out/ramp2/ramp2.sumocfg --out out/data.csv
    python -m mrldm_sumo bench --vehicles 20,100,1000 [--traci]

See docs/SUMO.md.
"""

import argparse
import json
import os
import sys
from collections.abc import Sequence
from typing import Any

from mrldm.service import BUILTIN_PROFILES, ServiceError, Terminated, handle_termination

from . import export, report, scenarios
from .network import NetworkError
from .run import RunOptions, run


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("sumocfg", help="the scenario's .sumocfg, or its .net.xml with --routes")
    p.add_argument("--routes", default=None, help="route file(s) for a .net.xml scenario")
    p.add_argument("--steps", type=int, default=600, help="SUMO steps to run (default 600)")
    p.add_argument("--seed", type=int, default=1, help="SUMO's random seed")
    p.add_argument("--prefix", default=None, help="mrldm service prefix (default: mrldm-sumo-<pid>)")
    p.add_argument("--config", default=None, help="a mrldm serve configuration (its profiles)")
    p.add_argument("--mrldm", dest="mrldm_bin", default=None, help="the mrldm executable")
    p.add_argument("--deadline-ms", type=float, default=5.0, help="per-step deadline for the service's answer")
    p.add_argument(
        "--wait-mode",
        default="event",
        choices=["spin", "hybrid", "event"],
        help="wait mode of a service this command starts",
    )
    p.add_argument("--traci", action="store_true", help="TraCI to a sumo process instead of libsumo in process")
    p.add_argument("--gui", action="store_true", help="run sumo-gui (implies --traci)")
    p.add_argument(
        "--ramp-lane",
        action="append",
        default=None,
        help="pair only this merge (its ramp lane's SUMO id; repeatable; default: every merge found)",
    )
    p.add_argument(
        "--main-lane", default=None, help="with one --ramp-lane: the lane it merges into, to pair a lane not detected"
    )
    p.add_argument("--upstream-m", type=float, default=400.0, help="zone before each ramp, m")
    p.add_argument("--downstream-m", type=float, default=200.0, help="zone after the last ramp, m")
    p.add_argument(
        "--apply",
        default="lags",
        choices=["lags", "all"],
        help="apply answers to the lags only (default) or to every controlled vehicle",
    )
    p.add_argument(
        "--speed-mode",
        type=_speed_mode,
        default=None,
        help="SUMO speed mode of the commanded vehicles (0-127; default SUMO's 31; " "30 drops the safe-speed check)",
    )
    p.add_argument("--sumo-arg", action="append", default=[], help="an extra SUMO option (repeatable)")


def _speed_mode(text: str) -> int:
    try:
        mode = int(text)
    except ValueError:
        mode = -1
    if not 0 <= mode <= 127:
        raise argparse.ArgumentTypeError(f"{text!r}: a SUMO speed mode is an integer in 0-127 (bits 0-6)")
    return mode


def _options(a: argparse.Namespace, **over: Any) -> RunOptions:
    o = RunOptions(
        steps=a.steps,
        seed=a.seed,
        prefix=a.prefix or f"mrldm-sumo-{os.getpid()}",
        config=a.config,
        mrldm_bin=a.mrldm_bin,
        deadline_ms=a.deadline_ms,
        wait_mode=a.wait_mode,
        traci=a.traci or a.gui,
        gui=a.gui,
        ramp_lanes=a.ramp_lane,
        main_lane=a.main_lane,
        upstream_m=a.upstream_m,
        downstream_m=a.downstream_m,
        apply=a.apply,
        speed_mode=a.speed_mode,
        sumo_args=[x for arg in a.sumo_arg for x in arg.split()],
        routes=a.routes,
    )
    for k, v in over.items():
        setattr(o, k, v)
    return o


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mrldm_sumo", description=(__doc__ or "").split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    ex = sub.add_parser("example", help="write an example on-ramp scenario")
    ex.add_argument("name", choices=sorted(scenarios.SCENARIOS))
    ex.add_argument("out")
    ex.add_argument("--demand-scale", type=float, default=1.0, help="scale both flows")
    ex.add_argument("--end-s", type=float, default=3600.0, help="when the flows stop, s")
    r = sub.add_parser("run", help="one run with mrldm lags (or --sumo-only)")
    _common(r)
    r.add_argument("--profile", default="default", help="the lags' driver profile")
    r.add_argument("--sumo-only", action="store_true", help="SUMO alone (no service), same outputs")
    r.add_argument("--out", required=True, help="output directory")
    c = sub.add_parser("compare", help="SUMO alone beside SUMO with mrldm lags, one run per profile")
    _common(c)
    c.add_argument("--profiles", default=",".join(BUILTIN_PROFILES), help="comma list of profiles")
    c.add_argument("--out", required=True, help="output directory (report.md and its PNGs)")
    e = sub.add_parser("export", help="a run's merges as calibration data (docs/CALIBRATION.md format)")
    _common(e)
    e.add_argument("--profile", default="default")
    e.add_argument("--sumo-only", action="store_true", help="export SUMO's own merging")
    e.add_argument("--out", required=True, help="the data file to write")
    e.add_argument(
        "--decisions", default=None, help="also write the lags' decisions at every sample (interaction_id,t,decision)"
    )
    b = sub.add_parser("bench", help="cost per step: SUMO, the host, the service round trip")
    b.add_argument("--vehicles", default="20,100,1000", help="comma list of vehicle counts")
    b.add_argument("--steps", type=int, default=300, help="measured steps per count")
    b.add_argument("--traci", action="store_true", help="TraCI instead of libsumo")
    b.add_argument("--mrldm", dest="mrldm_bin", default=None, help="the mrldm executable")
    b.add_argument("--wait-mode", default="event", choices=["spin", "hybrid", "event"])
    b.add_argument("--json", default=None, help="write the results as JSON")
    a = ap.parse_args(argv)
    # SIGTERM, SIGHUP and Ctrl-C stop a run cleanly: SUMO and the service
    # closed, the outputs of the steps run written, exit status 128 + signal.
    handle_termination()
    try:
        if a.cmd == "example":
            cfg = scenarios.write(a.name, a.out, demand_scale=a.demand_scale, end_s=a.end_s)
            print(cfg)
        elif a.cmd == "run":
            s, _ = run(a.sumocfg, _options(a, mrldm=not a.sumo_only, profile=a.profile, out=a.out))
            print(json.dumps({k: s[k] for k in ("merges", "collisions", "teleports", "timeouts", "decision_share")}))
        elif a.cmd == "compare":
            runs = {}
            try:
                runs["sumo"] = run(a.sumocfg, _options(a, mrldm=False, out=os.path.join(a.out, "sumo")))
                for p in [x for x in a.profiles.split(",") if x]:
                    runs[p] = run(a.sumocfg, _options(a, profile=p, out=os.path.join(a.out, p)))
            finally:
                # Stopped part way: the report of the runs that finished.
                if runs:
                    print(report.write(a.out, os.path.basename(a.sumocfg), runs))
        elif a.cmd == "bench":
            from . import bench

            counts = [int(x) for x in a.vehicles.split(",") if x]
            bench.main(counts, a.steps, a.traci, a.mrldm_bin, a.wait_mode, a.json)
        elif a.cmd == "export":
            stopped: Terminated | None = None
            try:
                s, host = run(a.sumocfg, _options(a, mrldm=not a.sumo_only, profile=a.profile, out=None))
            except Terminated as t:
                if t.partial is None:
                    # Stopped before SUMO ran a step: nothing to export.
                    export.write(a.out, [])
                    raise
                # Stopped part way: the merges completed so far are exported.
                s, host = t.partial  # type: ignore[misc]
                stopped = t
            found, without_lag = export.interactions(host.rows, set(host.merged_at), host.road)
            rows = export.write(a.out, found)
            if a.decisions:
                export.write_decisions(a.decisions, found)
            print(
                json.dumps(
                    {
                        "merges": s["merges"],
                        "interactions": len(found),
                        "merges_without_lag": without_lag,
                        "rows": rows,
                        "timeouts": s["timeouts"],
                        "out": a.out,
                        "stopped_by": s.get("stopped_by"),
                    }
                )
            )
            if stopped is not None:
                raise stopped
    except (NetworkError, ServiceError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except Terminated as t:
        print(f"python -m mrldm_sumo {a.cmd}: {t}; the outputs of the steps run are written", file=sys.stderr)
        return 128 + t.signum
    return 0


if __name__ == "__main__":
    sys.exit(main())
