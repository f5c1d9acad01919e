"""What pairing SUMO with mrldm costs per step, at a given number of
vehicles in the zone: SUMO's own step, the host's reading and writing, and
the service round trip (docs/SUMO.md, "Cost per step").

The scene: the ``ramp3`` road (3 main lanes) with the main road long enough
for N vehicles at 40 m spacing per lane, all inserted at t = 0 (one in ten
on the ramp, at most 8), the zone covering the whole road. After a warm-up
it times every step; SUMO alone runs the same scene for its step alone.
"""

import json
import os
import platform
import tempfile
from typing import Any

from . import scenarios
from .run import RunOptions, run

SPACING_M = 40.0
WARMUP = 50


def scene(n: int, out_dir: str) -> tuple[str, float]:
    """The bench scene of ``n`` vehicles in ``out_dir``: its .sumocfg and the main road's length."""
    ramp = min(8, n // 10)
    main = n - ramp
    per_lane = -(-main // 3)
    main_len = per_lane * SPACING_M + 200.0
    vehicles: list[tuple[str, int | str, float]] = [
        ("r_main", k % 3, 100.0 + (k // 3) * SPACING_M) for k in range(main)
    ]
    vehicles += [("r_ramp", 0, 20.0 + k * SPACING_M) for k in range(ramp)]
    params: dict[str, Any] = dict(angle=0.0, origin=(0.0, 0.0), bend_m=0.0, main_len=main_len, out_len=4000.0)
    cfg = scenarios.write("ramp3", out_dir, params=params, vehicles=vehicles)
    return cfg, main_len


def measure(
    n: int, steps: int, traci: bool, mrldm_bin: str | None = None, wait_mode: str = "event"
) -> dict[str, dict[str, Any]]:
    """SUMO alone and SUMO paired with mrldm on the scene of ``n`` vehicles."""
    d = tempfile.mkdtemp(prefix=f"mrldm-sumo-bench-{n}-")
    cfg, main_len = scene(n, d)
    out: dict[str, dict[str, Any]] = {}
    for paired in (False, True):
        opts = RunOptions(
            steps=steps + WARMUP,
            mrldm=paired,
            traci=traci,
            prefix=f"mrldm-sumo-bench-{os.getpid()}",
            mrldm_bin=mrldm_bin,
            wait_mode=wait_mode,
            deadline_ms=50.0,
            upstream_m=main_len + 50.0,
            downstream_m=4000.0,
        )
        summary, host = run(cfg, opts)
        t = {k: sorted(v[WARMUP:]) for k, v in host.timing.items()}

        def p50(xs: list[float]) -> float | None:
            return xs[len(xs) // 2] * 1e3 if xs else None

        def p99(xs: list[float]) -> float | None:
            return xs[int(0.99 * (len(xs) - 1))] * 1e3 if xs else None

        agents = host.counts["controlled_agent_steps"] / max(1, host.step_index)
        out["paired" if paired else "alone"] = {
            "sumo_p50_ms": p50(t["sumo"]),
            "sumo_p99_ms": p99(t["sumo"]),
            "host_p50_ms": p50(t["host"]),
            "host_p99_ms": p99(t["host"]),
            "service_p50_ms": p50(t["service"]),
            "service_p99_ms": p99(t["service"]),
            "controlled_per_step": agents,
            "timeouts": summary["timeouts"],
        }
    return out


def main(
    vehicles: list[int],
    steps: int,
    traci: bool,
    mrldm_bin: str | None = None,
    wait_mode: str = "event",
    json_path: str | None = None,
) -> list[dict[str, Any]]:
    """Measures each vehicle count and prints the table."""
    rows = []
    mode = "traci" if traci else "libsumo"
    print(f"{steps} measured steps after {WARMUP}; {mode}; service wait mode {wait_mode}; times in ms (p50 / p99)")
    print(
        f"{'vehicles':>8} | {'SUMO alone':>13} | {'SUMO paired':>13} | {'host r+w':>13} | {'service':>13} | "
        f"{'service/SUMO':>12}"
    )
    for n in vehicles:
        r = measure(n, steps, traci, mrldm_bin, wait_mode)
        a, p = r["alone"], r["paired"]
        ratio = p["service_p50_ms"] / p["sumo_p50_ms"] if p["sumo_p50_ms"] else None
        print(
            f"{n:>8} | {a['sumo_p50_ms']:6.3f} {a['sumo_p99_ms']:6.3f} | {p['sumo_p50_ms']:6.3f} {p['sumo_p99_ms']:6.3f} | "
            f"{p['host_p50_ms']:6.3f} {p['host_p99_ms']:6.3f} | {p['service_p50_ms']:6.3f} {p['service_p99_ms']:6.3f} | "
            f"{ratio:12.1%}"
        )
        rows.append({"vehicles": n, "mode": mode, **r})
    info = {
        "cpu": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
    }
    if json_path:
        with open(json_path, "w") as f:
            json.dump({"machine": info, "runs": rows}, f, indent=2)
    return rows
