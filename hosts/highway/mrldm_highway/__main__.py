"""``python -m mrldm_highway``: how fast the environments step.

    python -m mrldm_highway bench-steps [--steps 200] [--prefix P]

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
import time
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium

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


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mrldm_highway", description=(__doc__ or "").split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("bench-steps", help="policy steps per second, highway-env's IDM traffic and mrldm's")
    b.add_argument("--steps", type=int, default=200)
    b.add_argument("--prefix", default=f"mrldm-highway-bench-{os.getpid()}")
    b.add_argument("--mrldm", dest="mrldm_bin", default=None, help="the mrldm executable")
    a = ap.parse_args(argv)
    merge, _ = rate(lambda: gymnasium.make("merge-v0"), a.steps)
    idm_config = {"mrldm_lags": "idm"}
    idm, _ = rate(lambda: gymnasium.make("mrldm-merge-v0", ego="idm", config=idm_config), a.steps)
    config = {"mrldm_bin": a.mrldm_bin}
    ours, share = rate(lambda: gymnasium.make("mrldm-merge-v0", prefix=a.prefix, ego="idm", config=config), a.steps)
    print(f"merge-v0 (its own scene), IDM traffic:  {merge:6.1f} steps/s")
    print(f"mrldm-merge-v0, IDM lags:               {idm:6.1f} steps/s")
    print(f"mrldm-merge-v0, mrldm over shared memory: {ours:6.1f} steps/s ({share:.1%} of the time in the exchange)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
