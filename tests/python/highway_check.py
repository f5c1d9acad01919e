"""Checks of the highway-env integration (mrldm_highway), run by
tests/it/highway.rs against a real `mrldm serve`:

    python highway_check.py frame OUT.json
    python highway_check.py episodes OUT.json PREFIX PROFILE EPISODES
    python highway_check.py frozen OUT.json PREFIX SERVICE_PID
    python highway_check.py planners OUT.json PREFIX EPISODES

``frame``: every lane of the merge road, sampled along its length and
across it, against the frame: main lanes at their wire centre, the ramp's
segments from the straight part through the sine to the acceleration lane.
``episodes``: closed-loop episodes with highway-env's IDM/MOBIL ego on the
ramp; collisions, decisions and the service's counts. ``frozen``: the
service stopped (SIGSTOP) for part of an episode: every frame without an
answer falls back to highway-env's IDM, and the answers come back after.
``planners``: the planner benchmark (idm and gap egos against IDM and
aggressive lags) on a few episodes, twice, and its report; the gap rule on
gaps written out.
"""

import collections
import json
import os
import signal
import sys

import gymnasium
import mrldm_highway
import numpy as np
from mrldm_highway.frame import RAMP_LANE_ID, Frame


def frame(out):
    # highway-env's own merge-v0 builds the road; the frame reads it.
    env = gymnasium.make("merge-v0")
    env.reset(seed=0)
    net = env.unwrapped
    f = Frame.of(net.road.network)
    header = f.header()
    centres = {header.lanes[k].id: header.lanes[k].center_d_m for k in range(header.lane_count)}
    worst, sine_d, rows = 0.0, [], 0
    for start, ends in net.road.network.graph.items():
        for end, lanes in ends.items():
            for k, lane in enumerate(lanes):
                index = (start, end, k)
                wire = f.wire_lane(index)
                assert wire is not None, index
                for lon in np.linspace(0.0, lane.length, 17):
                    for lat in (-1.0, 0.0, 1.5):
                        s, d = f.to_frame(lane.position(lon, lat))
                        x = lane.position(lon, lat)[0]
                        rows += 1
                        worst = max(worst, abs(s - x))
                        if index == ("k", "b", 0):
                            if lat == 0.0:
                                sine_d.append(d)
                        elif index == ("j", "k", 0):
                            # Straight, parallel to the main road, 10.5 m to its right.
                            worst = max(worst, abs(d - (-(lane.start[1] - 4.0) - lat)))
                        else:
                            worst = max(worst, abs(d - (centres[wire] - lat)))
    # The sine segment runs from the straight ramp's offset to the
    # acceleration lane's, monotonically.
    monotone = all(b >= a - 1e-9 for a, b in zip(sine_d, sine_d[1:], strict=False))
    out_json = {
        "rows": rows,
        "worst": worst,
        "sine_from": sine_d[0],
        "sine_to": sine_d[-1],
        "monotone": monotone,
        "ramp_end_s": f.ramp_end_s,
        "ramp_centre": centres[RAMP_LANE_ID],
    }
    env.close()
    json.dump(out_json, open(out, "w"))


def episodes(out, prefix, profile, n):
    env = gymnasium.make(
        "mrldm-merge-v0",
        profile=profile,
        prefix=prefix,
        ego="idm",
        # A deadline no loaded test machine misses: this check is about the
        # closed loop; the fallback has its own.
        config={"mrldm_start_service": False, "mrldm_deadline_s": 1.0},
    )
    decisions, crashes, counts, merged = collections.Counter(), 0, collections.Counter(), 0
    for seed in range(n):
        env.reset(seed=seed)
        for _ in range(30):
            _, _, terminated, truncated, info = env.step(1)
            if terminated or truncated:
                break
        for v in info["mrldm"]["decisions"].values():
            decisions[v] += 1
        crashes += len(info["mrldm"]["crashed"])
        counts.update(info["mrldm"]["counts"])
        ego = env.unwrapped.vehicle
        merged += int(ego.lane_index[2] != 2 and ego.lane_index[0] in ("b", "c"))
    env.close()
    result = {"decisions": dict(sorted(decisions.items())), "crashes": crashes, "counts": counts, "merged": merged}
    json.dump(result, open(out, "w"))


def frozen(out, prefix, pid):
    config = {"mrldm_start_service": False, "mrldm_deadline_s": 0.1}
    env = gymnasium.make("mrldm-merge-v0", prefix=prefix, ego="idm", config=config)
    env.reset(seed=3)
    phases = []
    for phase in ("before", "frozen", "after"):
        if phase == "frozen":
            os.kill(pid, signal.SIGSTOP)
        if phase == "after":
            os.kill(pid, signal.SIGCONT)
        start = dict(env.unwrapped.road.counts)
        for _ in range(3):
            _, _, terminated, truncated, info = env.step(1)
            if terminated or truncated:
                break
        now = info["mrldm"]["counts"]
        phases.append({k: now[k] - start[k] for k in now})
    env.close()
    json.dump(phases, open(out, "w"))


def planners(out, prefix, n):
    import pathlib
    import tempfile

    from mrldm_highway import bench, report
    from mrldm_highway.planners import GapRule

    rule = GapRule()
    accepts = {
        "open road": rule.accepts(25.0, None, None),
        "lead 30 m": rule.accepts(25.0, (30.0, 25.0), None),
        "lead 10 m": rule.accepts(25.0, (10.0, 25.0), None),
        "lag 40 m, same speed": rule.accepts(25.0, None, (40.0, 25.0)),
        "lag 40 m, 10 m/s faster": rule.accepts(25.0, None, (40.0, 35.0)),
        "standing, lag 8 m at 5 m/s": rule.accepts(0.0, None, (8.0, 5.0)),
    }
    # A lag on the main lane's previous segment is the gap merger's lag too:
    # the ego at the start of the acceleration lane (x = 235 m), a vehicle
    # of main lane 1 still on segment a-b (x = 225 m).
    env = gymnasium.make("mrldm-merge-v0", ego="gap", config={"mrldm_lags": "idm"})
    env.reset(seed=0)
    base = env.unwrapped
    net = base.road.network
    ego, other = base.vehicle, base.road.vehicles[1]
    base.road.vehicles[:] = [ego, other]
    for v, index, lon in ((ego, ("b", "c", 2), 5.0), (other, ("a", "b", 1), 225.0)):
        v.lane_index, v.lane = index, net.get_lane(index)
        v.position = v.lane.position(lon, 0.0)
    lead, lag = ego.neighbours(net.get_lane(("b", "c", 1)))
    segments = {"lead": lead, "lag": lag}
    env.close()

    def finite(row):
        # JSON has no NaN or infinity (not merged, no closing vehicle): null.
        return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in row.items()}

    runs, rows = [], []
    with tempfile.TemporaryDirectory() as d:
        for k in range(2):
            where = pathlib.Path(d) / str(k)
            episodes = bench.run(
                ["idm", "gap"], ["idm", "aggressive"], n, where, prefix=prefix, progress=lambda _: None
            )
            runs.append([finite(e.row()) for e in episodes])
            summaries = report.write(episodes, where)
            rows = [finite(vars(s)) for s in summaries]
            back = [finite(e.row()) for e in bench.read_episodes(where / "episodes.csv")]
            assert back == runs[-1], (back, runs[-1])
            assert (where / "report.md").read_text().count("\n| ") >= 4
            assert (where / "outcomes.png").stat().st_size > 10_000 and (where / "gaps.png").stat().st_size > 10_000
    result = {"accepts": accepts, "episodes": runs[0], "same": runs[0] == runs[1], "summaries": rows}
    json.dump({**result, "segments": segments}, open(out, "w"))


if __name__ == "__main__":
    mode, out = sys.argv[1], sys.argv[2]
    if mode == "frame":
        frame(out)
    elif mode == "episodes":
        episodes(out, sys.argv[3], sys.argv[4], int(sys.argv[5]))
    elif mode == "planners":
        planners(out, sys.argv[3], int(sys.argv[4]))
    else:
        frozen(out, sys.argv[3], int(sys.argv[4]))
    assert mrldm_highway.MrldmMergeEnv is not None
