"""A small co-simulation master for mrldm.fmu, written with FMPy.

Drives a merge scene: a main lane with a platoon of controlled vehicles
and a ramp whose vehicle (scripted here, not controlled) changes onto the
main lane. Each step the master sets every agent's state, calls
fmi3DoStep, reads the accelerations and decisions, and integrates the
controlled vehicles with them. It writes every step's inputs and outputs
as JSON, so another client can replay the inputs and compare.

    python fmu_master.py MRLDM.FMU OUT.json --mode embedded|service
        [--prefix P] [--deadline S] [--steps N] [--agents N] [--capacity N]
"""

import argparse
import json
import shutil
import sys

from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Slave

MAIN, RAMP = 0, 1
CONTROLLED, MERGING = 1, 2


def scene(n_main):
    """The initial agents: n_main controlled vehicles on lane 0, one merger on lane 1."""
    agents = []
    for k in range(n_main):
        agents.append(dict(id=k + 1, lane=0, flags=CONTROLLED, profile=k % 3, s=200.0 - 28.0 * k, d=0.0,
                           v=24.0 + 0.5 * (k % 3), a=0.0, length=4.6, width=1.8))
    agents.append(dict(id=100, lane=1, flags=MERGING, profile=0, s=150.0, d=-3.5, v=22.0, a=0.0,
                       length=4.4, width=1.8))
    return agents


def advance(agents, accelerations, controlled, t, dt):
    """Integrates the controlled vehicles with their accelerations; moves the merger by script."""
    for a, acc, c in zip(agents, accelerations, controlled, strict=False):
        if c:
            a["a"] = acc
            v = max(0.0, a["v"] + acc * dt)
            a["s"] += 0.5 * (a["v"] + v) * dt
            a["v"] = v
        else:
            a["s"] += a["v"] * dt
            if a["flags"] & MERGING and t >= 2.0:
                a["d"] = min(0.0, a["d"] + 0.7 * dt)
                if a["d"] >= -1.75:
                    a["lane"] = 0
                if a["d"] >= 0.0:
                    a["flags"] = 0


def main():
    p = argparse.ArgumentParser()
    p.add_argument("fmu")
    p.add_argument("out")
    p.add_argument("--mode", choices=["embedded", "service"], default="embedded")
    p.add_argument("--prefix", default="mrldm")
    p.add_argument("--deadline", type=float, default=0.001)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--agents", type=int, default=8)
    p.add_argument("--capacity", type=int, default=16)
    p.add_argument("--dt", type=float, default=0.05)
    args = p.parse_args()

    md = read_model_description(args.fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    # The lane arrays' length, as the model description declares it.
    n_lanes = int(next(v for v in md.modelVariables if v.name == "lane_id").dimensions[0].start)
    enums = {t.name: {i.name: int(i.value) for i in t.items} for t in md.typeDefinitions}
    unzipdir = extract(args.fmu)
    log = []

    def logger(env, status, category, message):
        log.append((status, category.decode(), message.decode()))

    fmu = FMU3Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="master")
    fmu.instantiate(loggingOn=True, logMessage=logger)
    fmu.enterConfigurationMode()
    fmu.setUInt32([vr["capacity"]], [args.capacity])
    fmu.exitConfigurationMode()
    fmu.setInt64([vr["mode"]], [enums["Mode"][args.mode]])
    fmu.setString([vr["prefix"]], [args.prefix])
    fmu.setFloat64([vr["deadline"]], [args.deadline])
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()

    cap = args.capacity
    lanes = [dict(id=0, kind=MAIN, merges_into=-1, center=0.0, width=3.5, start=0.0, end=float("inf")),
             dict(id=1, kind=RAMP, merges_into=0, center=-3.5, width=3.5, start=0.0, end=260.0)]

    def pad(xs, fill, n):
        return xs + [fill] * (n - len(xs))

    fmu.setUInt32([vr["lane_count"]], [len(lanes)])
    fmu.setInt32([vr["lane_id"], vr["lane_merges_into"]],
                 pad([ln["id"] for ln in lanes], 0, n_lanes) + pad([ln["merges_into"] for ln in lanes], -1, n_lanes))
    fmu.setInt64([vr["lane_kind"]], pad([ln["kind"] for ln in lanes], MAIN, n_lanes))
    fmu.setFloat64([vr["lane_center_d"], vr["lane_width"], vr["lane_start_s"], vr["lane_end_s"]],
                   pad([ln["center"] for ln in lanes], 0.0, n_lanes) + pad([ln["width"] for ln in lanes], 3.5, n_lanes)
                   + pad([ln["start"] for ln in lanes], 0.0, n_lanes) + pad([ln["end"] for ln in lanes], 0.0, n_lanes))

    agents = scene(args.agents)
    n = len(agents)
    steps = []
    t = 0.0
    for _ in range(args.steps):
        inputs = [dict(a) for a in agents]
        fmu.setUInt32([vr["agent_count"]], [n])
        fmu.setUInt64([vr["id"]], pad([a["id"] for a in agents], 0, cap))
        fmu.setInt32([vr["lane"]], pad([a["lane"] for a in agents], 0, cap))
        fmu.setUInt32([vr["flags"], vr["profile"]],
                      pad([a["flags"] for a in agents], 0, cap) + pad([a["profile"] for a in agents], 0, cap))
        fmu.setFloat64([vr[x] for x in ("s", "d", "v", "a", "length", "width")],
                       sum((pad([a[x] for a in agents], 0.0 if x not in ("length", "width") else 1.0, cap)
                            for x in ("s", "d", "v", "a", "length", "width")), []))
        fmu.doStep(currentCommunicationPoint=t, communicationStepSize=args.dt)
        acc = fmu.getFloat64([vr["acceleration"]], cap)
        dec = fmu.getInt64([vr["decision"]], cap)
        status = fmu.getInt64([vr["status"]], cap)
        probs = [fmu.getFloat64([vr[x]], cap) for x in ("p_yield_behind", "p_yield_ahead", "p_block", "p_do_nothing")]
        merger = fmu.getUInt64([vr["merger_id"]], cap)
        step_status = fmu.getInt64([vr["step_status"]], 1)[0]
        answered = fmu.getUInt32([vr["agents_answered"]], 1)[0]
        controlled = [bool(a["flags"] & CONTROLLED) for a in agents]
        steps.append(dict(t=t, dt=args.dt, agents=inputs, step_status=step_status, answered=answered,
                          acceleration=list(acc[:n]), decision=list(dec[:n]), status=list(status[:n]),
                          probabilities=[list(p[:n]) for p in probs], merger_id=list(merger[:n])))
        advance(agents, acc[:n], controlled, t, args.dt)
        t += args.dt

    fmu.terminate()
    fmu.freeInstance()
    shutil.rmtree(unzipdir, ignore_errors=True)
    lanes_out = [dict(ln, end=None if ln["end"] == float("inf") else ln["end"]) for ln in lanes]
    with open(args.out, "w") as f:
        json.dump(dict(mode=args.mode, lanes=lanes_out, steps=steps, log=log), f)
    decisions = sorted({d for s in steps for d in s["decision"]})
    print(json.dumps(dict(steps=len(steps), decisions=decisions,
                          fallback_steps=sum(1 for s in steps if s["step_status"] != 0))))


if __name__ == "__main__":
    sys.exit(main())
