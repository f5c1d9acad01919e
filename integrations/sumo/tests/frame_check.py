"""Checks the frame mapping of docs/SUMO.md against SUMO's own geometry on
the example networks: vehicles put at known lane positions are published
with the s, d, lane and end_s the docs define. Oracles: SUMO's road
distance (simulation.getDistanceRoad) for s, and the distance between lane
centre lines in the network's geometry for d. Prints one JSON line per
check; exits non-zero on the first mismatch."""

import json
import math
import sys
import tempfile
from typing import Any

import libsumo as sim
import sumolib
from mrldm_sumo import network, scenarios
from mrldm_sumo.host import SumoHost

TOL_S = 0.05
TOL_D = 0.05


def centre_offset(net: Any, lane_a: str, lane_b: str, pos: float) -> float:
    """Signed distance (left positive) from lane_a's centre line to
    lane_b's, at ``pos`` along lane_a."""
    la, lb = net.getLane(lane_a), net.getLane(lane_b)
    x, y = sumolib.geomhelper.positionAtShapeOffset(la.getShape(), pos)
    x2, y2 = sumolib.geomhelper.positionAtShapeOffset(la.getShape(), min(pos + 1.0, la.getLength()))
    hx, hy = (x2 - x) / math.hypot(x2 - x, y2 - y), (y2 - y) / math.hypot(x2 - x, y2 - y)
    bp = sumolib.geomhelper.polygonOffsetWithMinimumDistanceToPoint((x, y), lb.getShape())
    bx, by = sumolib.geomhelper.positionAtShapeOffset(lb.getShape(), bp)
    return float(-hy * (bx - x) + hx * (by - y))


def main() -> int:
    failures = 0
    # The networks whose merge edge carries the ramp lane (junction2 has none).
    for name in ("ramp2", "ramp3", "weave2"):
        d = tempfile.mkdtemp(prefix=f"mrldm-frame-{name}-")
        cfg = scenarios.write(name, d, end_s=1)
        netf = cfg.replace(".sumocfg", ".net.xml")
        net = sumolib.net.readNet(netf, withInternal=True)
        road = network.find_road(netf)
        (merge,) = road.ramps
        sim.start(["sumo", "-c", cfg, "--no-step-log", "true", "--begin", "0", "--end", "100"])
        host = SumoHost(sim, road, None)
        lanes = road.lanes
        main_lanes = list(net.getEdge("merge").getLanes())
        probes = [
            ("main_in", 0, 900.0),
            ("main_in", net.getEdge("main_in").getLaneNumber() - 1, 1000.0),
            ("ramp", 0, 200.0),
            ("merge", 0, 50.0),
            ("merge", 1, 10.0),
            ("merge", net.getEdge("merge").getLaneNumber() - 1, 80.0),
            ("main_out", 0, 60.0),
        ]
        sim.route.add("probe_main", ["main_in", "merge", "main_out"])
        sim.route.add("probe_ramp", ["ramp", "merge", "main_out"])
        for k, (edge, lane, pos) in enumerate(probes):
            vid = f"probe{k}"
            route = "probe_ramp" if edge == "ramp" or (edge == "merge" and lane == 0) else "probe_main"
            sim.vehicle.add(vid, route, departLane=str(lane) if edge in ("main_in", "ramp") else "0", departSpeed="0")
            sim.vehicle.setSpeedMode(vid, 0)
            sim.vehicle.setLaneChangeMode(vid, 0)
            sim.vehicle.moveTo(vid, f"{edge}_{lane}", pos)
            sim.vehicle.setSpeed(vid, 0.0)
        sim.simulationStep()
        agents, meta = host.observe()
        vids = [m[0] for m in meta]
        by_vid = {v: agents[i] for i, v in enumerate(vids)}
        for k, (edge, lane, pos) in enumerate(probes):
            vid = f"probe{k}"
            a = by_vid.get(vid)
            lane_id = f"{edge}_{lane}"
            want_s = 0.0
            if edge == "merge":
                want_s = pos
            elif edge in ("main_in", "ramp"):
                want_s = -sim.simulation.getDistanceRoad(edge, pos, "merge", 0.0, isDriving=True)
            elif edge == "main_out":
                want_s = sim.simulation.getDistanceRoad("merge", 0.0, "main_out", pos, isDriving=True)
            logical = road.logical(lane_id)
            assert logical is not None, f"{lane_id} is on the chain"
            want_lane = network.RAMP_LANE_ID if logical.kind != "main" else logical.id
            ok = a is not None
            got: dict[str, Any] = {}
            if a is not None:
                got = {"s": float(a["s_m"]), "d": float(a["d_m"]), "lane": int(a["lane"])}
                # d: the lane's centre relative to the target lane, measured on the merge edge's geometry.
                ref_lane = main_lanes[logical.id + 1].getID() if logical.kind == "main" else main_lanes[0].getID()
                want_d = centre_offset(net, merge.main_lane, ref_lane, 20.0)
                ok = abs(got["s"] - want_s) < TOL_S and abs(got["d"] - want_d) < TOL_D and got["lane"] == want_lane
                got["want_s"], got["want_d"], got["want_lane"] = want_s, want_d, want_lane
            ramp_end = lanes[-1].end_s
            want_end = net.getLane(merge.ramp_lane).getLength()
            ok = ok and abs(ramp_end - want_end) < 1e-9 and host.lead_header.lanes[len(lanes) - 1].end_s_m == ramp_end
            print(json.dumps({"network": name, "probe": lane_id, "pos": pos, "ok": ok, **got}))
            failures += 0 if ok else 1
        sim.close()
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
