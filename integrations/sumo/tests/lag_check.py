"""The SUMO host's lag rule (``run.lags_of``, which exports, metrics and
plots use) against the service's own answer, on constructed rows: each
scene goes to a real ``mrldm serve`` as a snapshot on the corridor4 road
(four merges, one on the left), and every lag the service names must be
the one ``lags_of`` names, and no other. Prints one JSON line per scene;
exits non-zero on the first disagreement.

Usage: python lag_check.py PREFIX (``MRLDM_BIN`` or the kit's search
finds ``mrldm``)."""

import json
import os
import sys
import tempfile

import mrldm as ipc
from mrldm.service import Service, wait_for
from mrldm_sumo import network, scenarios
from mrldm_sumo.host import Row
from mrldm_sumo.run import lags_of

# (vehicle, kind, lane, front s, length, d offset from the lane's centre)
Scene = list[tuple[str, str, int, float, float, float]]


def scenes(road: network.Road) -> dict[str, Scene]:
    r = {x.lane_id: x for x in road.ramps}
    right, left, weave, junction = (r[100], r[101], r[102], r[103])
    at = right.start_s + 100.0
    lt = left.start_s + 100.0
    return {
        # The lag's front 2 m ahead of the merger's, its rear behind it.
        "alongside": [("m", "merging", 100, at, 4.8, 0.0), ("a", "main", 0, at + 2.0, 4.8, 0.0)],
        # Fronts level: the lag is alongside.
        "level fronts": [("m", "merging", 100, at, 4.8, 0.0), ("a", "main", 0, at, 4.8, 0.0)],
        # A merger already partly in the lane (moving over), a truck behind.
        "partly in": [
            ("m", "merging", 100, at, 4.8, 1.6),
            ("t", "main", 0, at - 3.0, 16.0, 0.0),
            ("b", "main", 0, at - 40.0, 4.8, 0.0),
        ],
        # Two mergers of one ramp: the lag lags the nearer.
        "two mergers": [
            ("near", "merging", 100, at, 4.8, 0.0),
            ("far", "merging", 100, at + 40.0, 4.8, 0.0),
            ("l", "main", 0, at - 6.0, 4.8, 0.0),
            ("k", "main", 0, at + 20.0, 4.8, 0.0),
        ],
        # One lag two mergers would claim: the nearer has it, the other none.
        "one lag for two": [
            ("far", "merging", 100, at + 40.0, 4.8, 0.0),
            ("near", "merging", 100, at, 4.8, 0.0),
            ("l", "main", 0, at - 6.0, 4.8, 0.0),
        ],
        # A merger on the left ramp takes its lag in the left lane, not the right.
        "left ramp": [
            ("m", "merging", 101, lt, 4.8, 0.0),
            ("r", "main", 0, lt - 5.0, 4.8, 0.0),
            ("l", "main", 1, lt - 10.0, 4.8, 0.0),
        ],
        # Mergers of two ramps on one lane, and the weave's and the junction's.
        "corridor": [
            ("a", "merging", 100, at, 4.8, 0.0),
            ("x", "main", 0, at - 15.0, 4.8, 0.0),
            ("w", "merging", 102, weave.start_s + 50.0, 4.8, 0.0),
            ("y", "main", 0, weave.start_s + 30.0, 4.8, 0.0),
            ("j", "merging", 103, junction.end_s - 5.0, 4.8, 0.0),
            ("z", "main", 0, junction.end_s - 30.0, 4.8, 0.0),
        ],
    }


def main() -> int:
    prefix = sys.argv[1]
    d = tempfile.mkdtemp(prefix="mrldm-lag-check-")
    cfg = scenarios.write("corridor4", d, end_s=1)
    road = network.find_road(cfg.replace(".sumocfg", ".net.xml"))
    lanes = {lane.id: lane for lane in road.lanes}
    header = ipc.SnapshotHeader(lane_count=len(road.lanes), dt_s=0.1)
    kinds = {"main": ipc.LANE_MAIN, "ramp": ipc.LANE_RAMP, "auxiliary": ipc.LANE_AUXILIARY}
    for k, lane in enumerate(road.lanes):
        header.lanes[k] = ipc.Lane(
            id=lane.id,
            kind=kinds[lane.kind],
            merges_into=lane.merges_into,
            center_d_m=lane.center_d,
            width_m=lane.width,
            start_s_m=lane.start_s if lane.kind != "main" else 0.0,
            end_s_m=lane.end_s if lane.kind != "main" else 0.0,
        )
    failures = 0
    service = Service(prefix, os.environ.get("MRLDM_BIN"), log=os.path.join(d, "serve.log"))
    with ipc.Host(prefix, max_agents=64) as host:
        wait_for(host, service)
        for step, (name, scene) in enumerate(scenes(road).items()):
            rows = [
                Row(0.0, v, kind, lane, s, lanes[lane].center_d + dd, 20.0, ln, "")
                for v, kind, lane, s, ln, dd in scene
            ]
            agents = (ipc.AgentState * len(rows))()
            for i, r in enumerate(rows):
                flags = ipc.MERGING if r.kind == "merging" else ipc.CONTROLLED
                agents[i] = ipc.AgentState(
                    id=i + 1, lane=r.lane, flags=flags, s_m=r.s, d_m=r.d, v_mps=r.v, length_m=r.length, width_m=1.8
                )
            header.sequence = step + 1
            header.time_s = 0.1 * step
            answer, commands = host.step(header, agents, 2.0)
            by_id = {i + 1: r.vehicle for i, r in enumerate(rows)}
            controlled = [r for r in rows if r.kind != "merging"]
            answered = {
                by_id[c.merger_id]: controlled[k].vehicle
                for k, c in enumerate(commands)
                if c.merger_id != ipc.NO_MERGER
            }
            ours = {m: lag.vehicle for m, lag in lags_of(rows, road.targets()).items()}
            ok = answer.status == 0 and answered == ours
            print(json.dumps({"scene": name, "ok": ok, "service": answered, "lags_of": ours, "status": answer.status}))
            failures += 0 if ok else 1
    service.close()
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
