"""``python -m mrldm_highway``: the planner benchmark and how fast the
environments step (docs/HIGHWAY.md).

    python -m mrldm_highway bench-planners --out DIR [--episodes 200] [--planners idm,gap,policy]
        [--traffic idm,default,polite,cooperative,aggressive,passive,population]
        [--policy FILE.zip] [--mrldm-config POPULATION.toml]
    python -m mrldm_highway report DIR
    python -m mrldm_highway train-policy --out FILE.zip [--minutes 5]
    python -m mrldm_highway bench-steps [--steps 200] [--prefix P]

``bench-planners`` runs every planner against every traffic on the same
seeds and writes ``episodes.csv``, ``report.md`` and two PNGs; ``report``
writes the report again from ``episodes.csv``. ``train-policy`` (needs
stable-baselines3 and PyTorch) trains the ``policy`` planner on IDM traffic.

``bench-steps``:
Policy steps per second of highway-env's ``merge-v0`` (its own scene and
IDM traffic), of ``mrldm-merge-v0`` with highway-env's IDM for the lags
(``mrldm_lags="idm"``, the same scene) and with mrldm lags over shared
memory (a service started when none answers under the prefix); the ego in
``mrldm-merge-v0`` is highway-env's IDM/MOBIL vehicle on the ramp. Also the
share of the time spent in the exchange with the service
(docs/HIGHWAY.md).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium
from mrldm.service import Terminated, handle_termination

from . import env as _env  # noqa: F401 (registers mrldm-merge-v0)


def rate(make: Callable[[], Any], steps: int) -> tuple[float, float]:
    """Policy steps per second over ``steps``, and the exchange's share."""
    env = make()
    env.reset(seed=0)
    exchange, started = 0.0, time.perf_counter()
    for k in range(steps):
        # merge-v0 prints two lines a step (highway-env 1.10.1): not timed output.
        with contextlib.redirect_stdout(io.StringIO()):
            _, _, terminated, truncated, info = env.step(1)
        if terminated or truncated:
            exchange += info.get("mrldm", {}).get("exchange_s", 0.0)
            env.reset(seed=k + 1)
    wall = time.perf_counter() - started
    exchange += getattr(env.unwrapped.road, "exchange_s", 0.0)
    env.close()
    return steps / wall, exchange / wall


def bench_steps(a: argparse.Namespace) -> int:
    """Steps per second of merge-v0 and mrldm-merge-v0, IDM and mrldm lags."""
    merge, _ = rate(lambda: gymnasium.make("merge-v0"), a.steps)
    idm_config = {"mrldm_lags": "idm"}
    idm, _ = rate(lambda: gymnasium.make("mrldm-merge-v0", ego="idm", config=idm_config), a.steps)
    config = {"mrldm_bin": a.mrldm_bin}
    ours, share = rate(lambda: gymnasium.make("mrldm-merge-v0", prefix=a.prefix, ego="idm", config=config), a.steps)
    print(f"merge-v0 (its own scene), IDM traffic:  {merge:6.1f} steps/s")
    print(f"mrldm-merge-v0, IDM lags:               {idm:6.1f} steps/s")
    print(f"mrldm-merge-v0, mrldm over shared memory: {ours:6.1f} steps/s ({share:.1%} of the time in the exchange)")
    return 0


def bench_planners(a: argparse.Namespace) -> int:
    """Every planner against every traffic; the episodes and the report."""
    from . import bench, report

    out = Path(a.out)
    episodes = bench.run(
        a.planners.split(","),
        a.traffic.split(","),
        a.episodes,
        out,
        first_seed=a.seed,
        policy_path=a.policy,
        mrldm_config=a.mrldm_config,
        mrldm_bin=a.mrldm_bin,
    )
    summaries = report.write(episodes, out)
    print(report.table(summaries))
    return 0


def write_report(a: argparse.Namespace) -> int:
    """The report again, from a run's episodes.csv."""
    from . import bench, report

    out = Path(a.dir)
    print(report.table(report.write(bench.read_episodes(out / "episodes.csv"), out)))
    return 0


def train_policy(a: argparse.Namespace) -> int:
    """The ``policy`` planner, trained on IDM traffic."""
    from . import training

    steps = training.train(Path(a.out), minutes=a.minutes, seed=a.seed)
    print(f"trained {steps} policy steps in {a.minutes} min; saved {a.out}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mrldm_highway", description=(__doc__ or "").split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("bench-steps", help="policy steps per second, highway-env's IDM traffic and mrldm's")
    b.add_argument("--steps", type=int, default=200)
    b.add_argument("--prefix", default=f"mrldm-highway-bench-{os.getpid()}")
    b.add_argument("--mrldm", dest="mrldm_bin", default=None, help="the mrldm executable")
    b.set_defaults(run=bench_steps)
    p = sub.add_parser("bench-planners", help="ego planners against IDM and mrldm traffic, the same seeds")
    p.add_argument("--out", required=True, help="directory for episodes.csv, report.md and the PNGs")
    p.add_argument("--episodes", type=int, default=200, help="episodes per planner and traffic")
    p.add_argument("--seed", type=int, default=0, help="the first episode's seed")
    p.add_argument("--planners", default="idm,gap,policy", help="comma list of idm, gap, policy")
    p.add_argument(
        "--traffic",
        default="idm,default,polite,cooperative,aggressive,passive",
        help="comma list: idm, a mrldm profile, or population (profile 0 of --mrldm-config)",
    )
    p.add_argument("--policy", default=None, help="the policy planner's model (train-policy's FILE.zip)")
    p.add_argument("--mrldm-config", default=None, help="a mrldm serve configuration (profiles, a population)")
    p.add_argument("--mrldm", dest="mrldm_bin", default=None, help="the mrldm executable")
    p.set_defaults(run=bench_planners)
    r = sub.add_parser("report", help="report.md and the PNGs again from DIR/episodes.csv")
    r.add_argument("dir")
    r.set_defaults(run=write_report)
    t = sub.add_parser("train-policy", help="train the policy planner on IDM traffic (stable-baselines3)")
    t.add_argument("--out", required=True, help="the model file to write (.zip)")
    t.add_argument("--minutes", type=float, default=5.0, help="wall-clock training time")
    t.add_argument("--seed", type=int, default=0)
    t.set_defaults(run=train_policy)
    a = ap.parse_args(argv)
    run: Callable[[argparse.Namespace], int] = a.run
    # SIGTERM, SIGHUP and Ctrl-C unwind: the rows written so far stay (they
    # are flushed as they come), the services are stopped, and the exit
    # status is 128 plus the signal.
    handle_termination()
    try:
        return run(a)
    except Terminated as t:
        print(f"python -m mrldm_highway {a.cmd}: {t}; what was measured so far is written", file=sys.stderr)
        raise


if __name__ == "__main__":
    raise SystemExit(main())
