"""SUMO runs as calibration data: the interaction format of docs/CALIBRATION.md.

One interaction per merge that had a lag (docs/SUMO.md, "Export"):

- the **merger** is a vehicle that entered the zone on the ramp and
  completed its lane change into the target main lane during the run;
- its **lag** is the vehicle it merged in front of: the lag (``lags_of``,
  the service's rule) at the merger's last step on the ramp;
- the **window** is the steps, up to and including that last step, in
  which that same vehicle was the merger's lag without a break (going back
  from the merge, it ends where another vehicle was the lag, or the merger
  entered the zone);
- the **leader** at a step is the vehicle nearest ahead of the lag in the
  lag's lane other than the merger (empty when none);
- ``ramp_end_s`` is where the acceleration lane ends, in the same frame;
- the **decision** at a step (``write_decisions``) is the one the service
  answered for the lag that step, empty before its first or without
  mrldm.
"""

import csv
from collections.abc import Iterable
from typing import Any

from .host import Row
from .network import Road
from .run import by_time, lags_of

# One interaction: its id, its sample rows (COLUMNS) and its decision rows.
Interaction = tuple[str, list[list[Any]], list[list[Any]]]

COLUMNS = [
    "interaction_id",
    "t",
    "lag_s",
    "lag_d",
    "lag_v",
    "lag_len",
    "merger_s",
    "merger_d",
    "merger_v",
    "merger_len",
    "leader_s",
    "leader_d",
    "leader_v",
    "leader_len",
    "ramp_end_s",
]


def interactions(rows: list[Row], merged: set[str], road: Road) -> tuple[list[Interaction], int]:
    """(id, [sample rows]) per merge with a lag, and the number of merges
    without one; ``rows`` are a run's zone rows, ``merged`` the SUMO ids
    that completed their merge, ``road`` the road they ran on (each
    sample's ``ramp_end_s`` is its merger's ramp's end)."""
    steps = by_time(rows)
    targets = road.targets()
    ends = {lane.id: lane.end_s for lane in road.lanes}
    # Per merger, the steps it was merging, with its lag and leader.
    track: dict[str, list[tuple[float, Row, Row | None, Row | None]]] = {}
    for t, rs in steps:
        lags = lags_of(rs, targets)
        for m in (r for r in rs if r.kind == "merging" and r.vehicle in merged):
            lag = lags.get(m.vehicle)
            leader = None
            if lag is not None:
                ahead = [
                    r for r in rs if r.kind == "main" and r.lane == lag.lane and r.s > lag.s and r.vehicle != m.vehicle
                ]
                leader = min(ahead, key=lambda r: r.s) if ahead else None
            track.setdefault(m.vehicle, []).append((t, m, lag, leader))
    out: list[Interaction] = []
    without_lag = 0
    for mid, seq in track.items():
        final = seq[-1][2]
        if final is None:
            without_lag += 1
            continue
        window: list[tuple[float, Row, Row, Row | None]] = []
        for t, m, lag, leader in reversed(seq):
            if lag is None or lag.vehicle != final.vehicle:
                break
            window.append((t, m, lag, leader))
        window.reverse()

        def veh(r: Row | None) -> list[Any]:
            return [r.s, r.d, r.v, r.length] if r is not None else ["", "", "", ""]

        iid = f"{mid}|{final.vehicle}"
        samples = [[iid, t] + veh(lag) + veh(m) + veh(leader) + [ends.get(m.lane, 0.0)] for t, m, lag, leader in window]
        # The lag's decision answered for that step ("" when none yet, or in SUMO-only runs).
        decisions = [[iid, t, lag.decision or ""] for t, m, lag, leader in window]
        out.append((iid, samples, decisions))
    return out, without_lag


def write(path: str, found: list[Interaction]) -> int:
    """Writes ``interactions`` output as a data file; returns the row count."""
    return _write(path, COLUMNS, (samples for _, samples, _ in found))


def write_decisions(path: str, found: list[Interaction]) -> int:
    """Writes the lags' decisions at every sample of ``interactions`` output
    (``interaction_id,t,decision``, the format of ``mrldm data synth
    --decisions``, which ``mrldm data label --decisions`` reads); returns the
    row count."""
    return _write(path, ["interaction_id", "t", "decision"], (decisions for _, _, decisions in found))


def _write(path: str, header: list[str], groups: Iterable[list[list[Any]]]) -> int:
    n = 0
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for rows in groups:
            w.writerows(rows)
            n += len(rows)
    return n
