"""An OSMP master written from the OSMP specification, with the official OSI
Python bindings (osi-python) and FMPy: it builds the SensorView of an
on-ramp scene each step, passes it to the FMU through the
``OSMPSensorViewIn.base.lo/.base.hi/.size`` integers, steps, and decodes
the ``OSMPTrafficUpdateOut`` buffer with the official bindings. The host
vehicle (the lag, driven by the FMU) moves where the TrafficUpdate says;
the merger and the others are scripted.

    python osmp_master.py FMU SCENE OUT.json [--steps N] [--bad KIND]

SCENE: ``straight`` (2 main lanes along x) or ``curved`` (3 main lanes on
an arc of radius 600 m, rotated 35 degrees and offset from the origin).
--bad feeds one bad input at step 50 (``empty``, ``negative`` size,
``truncated``, ``garbage``, ``nan``, ``no_ramp``, ``off_lane``) and goes
on.
"""

import argparse
import ctypes
import json
import math
import shutil
import sys

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from osi3.osi_lane_pb2 import Lane
from osi3.osi_sensorview_pb2 import SensorView
from osi3.osi_trafficupdate_pb2 import TrafficUpdate

DT = 0.1
WIDTH = 3.5


class Frame:
    """The road's reference line: s along, d across (left positive)."""

    def __init__(self, kind):
        self.kind = kind
        self.radius = 600.0
        self.angle = math.radians(35.0) if kind == "curved" else 0.0
        self.origin = (5000.0, -3000.0) if kind == "curved" else (0.0, 0.0)

    def local(self, s, d):
        if self.kind == "straight":
            return s, d, 0.0
        # An arc turning left: centre at (0, R); s = 0 at (0, 0).
        a = s / self.radius
        r = self.radius - d
        return r * math.sin(a), self.radius - r * math.cos(a), a

    def world(self, s, d):
        x, y, h = self.local(s, d)
        c, k = math.cos(self.angle), math.sin(self.angle)
        return self.origin[0] + c * x - k * y, self.origin[1] + k * x + c * y, h + self.angle

    def project(self, x, y):
        """(s, d) of a world point."""
        c, k = math.cos(self.angle), math.sin(self.angle)
        lx, ly = c * (x - self.origin[0]) + k * (y - self.origin[1]), -k * (x - self.origin[0]) + c * (y - self.origin[1])
        if self.kind == "straight":
            return lx, ly
        a = math.atan2(lx, self.radius - ly)
        return a * self.radius, self.radius - math.hypot(lx, self.radius - ly)


def lanes(frame, mains, ramp_from, ramp_to):
    """OSI lanes: mains 1..n from the target lane leftwards, the ramp 100;
    centre-line points every 10 m on a straight road, every 2 m on a curve
    (a chord of 2 m on a 600 m radius is 1 mm from the arc)."""
    step = 10 if frame.kind == "straight" else 2
    out = []
    for k in range(mains):
        lane = Lane()
        lane.id.value = k + 1
        c = lane.classification
        c.type = Lane.Classification.TYPE_DRIVING
        c.subtype = Lane.Classification.SUBTYPE_NORMAL
        c.centerline_is_driving_direction = True
        for s in range(-200, 801, step):
            x, y, _ = frame.world(float(s), k * WIDTH)
            p = c.centerline.add()
            p.x, p.y, p.z = x, y, 0.0
        if k + 1 < mains:
            c.left_adjacent_lane_id.add().value = k + 2
        if k > 0:
            c.right_adjacent_lane_id.add().value = k
        out.append(lane)
    ramp = Lane()
    ramp.id.value = 100
    c = ramp.classification
    c.type = Lane.Classification.TYPE_DRIVING
    c.subtype = Lane.Classification.SUBTYPE_ENTRY
    c.centerline_is_driving_direction = True
    s = ramp_from
    while s <= ramp_to + 1e-9:
        x, y, _ = frame.world(s, -WIDTH)
        p = c.centerline.add()
        p.x, p.y, p.z = x, y, 0.0
        s += step
    c.left_adjacent_lane_id.add().value = 1
    out[0].classification.right_adjacent_lane_id.add().value = 100
    out.append(ramp)
    return out


def add_vehicle(truth, frame, vid, s_front, d, v, lane_id, length=4.5, width=1.8):
    o = truth.moving_object.add()
    o.id.value = vid
    o.type = o.TYPE_VEHICLE
    x, y, h = frame.world(s_front - length / 2, d)
    o.base.position.x, o.base.position.y, o.base.position.z = x, y, 0.75
    o.base.orientation.yaw = h
    o.base.velocity.x, o.base.velocity.y, o.base.velocity.z = v * math.cos(h), v * math.sin(h), 0.0
    o.base.dimension.length, o.base.dimension.width, o.base.dimension.height = length, width, 1.5
    if lane_id is not None:
        o.moving_object_classification.assigned_lane_id.add().value = lane_id
    return o


def decision_of(update):
    for ref in update.source_reference:
        if ref.type == "net.mrldm.lag-decision":
            return dict(i.split("=", 1) for i in ref.identifier)
    return {}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("fmu")
    ap.add_argument("scene", choices=["straight", "curved"])
    ap.add_argument("out")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--bad", default=None)
    args = ap.parse_args()
    frame = Frame(args.scene)
    mains = 2 if args.scene == "straight" else 3
    road = lanes(frame, mains, 0.0, 250.0 if args.scene == "straight" else 200.0)

    md = read_model_description(args.fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipdir = extract(args.fmu)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="osmp")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()

    # The scripted vehicles: (id, s_front, d, v, lane) and the host's state.
    host = {"s": 90.0, "d": 0.0, "v": 25.0}
    leader = {"s": 200.0, "v": 24.0}
    merger = {"s": 110.0, "d": -WIDTH, "v": 23.0}
    left = {"s": 120.0, "v": 26.0}
    keep = []  # input buffers stay alive until their step ends
    steps, decisions, worst_d, worst_s, worst_v = [], set(), 0.0, 0.0, 0.0
    bad_seen = None
    for k in range(args.steps):
        t = k * DT
        view = SensorView()
        view.version.version_major, view.version.version_minor, view.version.version_patch = 3, 8, 0
        view.timestamp.seconds, view.timestamp.nanos = int(t), int(round((t - int(t)) * 1e9))
        view.host_vehicle_id.value = 1
        truth = view.global_ground_truth
        truth.host_vehicle_id.value = 1
        bad = args.bad if k == 50 else None
        if bad != "no_ramp":
            truth.lane.extend(road)
        else:
            truth.lane.extend(road[:-1])
        merging_lane = 100 if merger["d"] < -WIDTH / 2 else 1
        add_vehicle(truth, frame, 1, host["s"], host["d"], host["v"], 1)
        add_vehicle(truth, frame, 2, leader["s"], 0.0, leader["v"], 1)
        add_vehicle(truth, frame, 3, merger["s"], merger["d"], merger["v"], merging_lane)
        add_vehicle(truth, frame, 4, left["s"], WIDTH, left["v"], 2)
        if bad == "nan":
            truth.moving_object[2].base.position.x = float("nan")
        if bad == "off_lane":
            o = add_vehicle(truth, frame, 5, 150.0, 40.0, 20.0, None)
            del o
        data = view.SerializeToString()
        if bad == "truncated":
            data = data[: len(data) // 2]
        if bad == "garbage":
            data = b"\xff" * 64
        buf = ctypes.create_string_buffer(data, len(data))
        keep = [buf]
        address = ctypes.addressof(buf)
        lo = ctypes.c_int32(address & 0xFFFFFFFF).value
        hi = ctypes.c_int32(address >> 32).value
        size = len(data)
        if bad == "empty":
            lo, hi, size = 0, 0, 0
        if bad == "negative":
            size = -len(data)
        fmu.setInteger([vr["OSMPSensorViewIn.base.lo"], vr["OSMPSensorViewIn.base.hi"],
                        vr["OSMPSensorViewIn.size"]], [lo, hi, size])
        status = fmu.doStep(currentCommunicationPoint=t, communicationStepSize=DT)
        out_lo, out_hi, out_size = fmu.getInteger([vr["OSMPTrafficUpdateOut.base.lo"],
                                                   vr["OSMPTrafficUpdateOut.base.hi"],
                                                   vr["OSMPTrafficUpdateOut.size"]])
        raw = ctypes.string_at((out_hi & 0xFFFFFFFF) << 32 | (out_lo & 0xFFFFFFFF), out_size)
        update = TrafficUpdate()
        update.ParseFromString(raw)
        assert update.version.version_major == 3 and update.version.version_minor == 8, update.version
        ts = update.timestamp.seconds + update.timestamp.nanos * 1e-9
        assert abs(ts - (t + DT)) < 1e-6, (ts, t)
        ours = [u for u in update.update if u.id.value == 1]
        if bad is not None:
            bad_seen = {"status": status, "updates": len(update.update)}
        if not ours:
            assert bad is not None, f"step {k}: no update for the host vehicle"
            host["s"] += host["v"] * DT
        else:
            u = ours[0]
            ref = decision_of(u)
            a = float(ref.get("accel", "0"))
            s_new, d_new = frame.project(u.base.position.x, u.base.position.y)
            s_new += u.base.dimension.length / 2 if u.base.HasField("dimension") else 2.25
            v_new = math.hypot(u.base.velocity.x, u.base.velocity.y)
            if ref.get("decision", "none") != "none":
                decisions.add(ref["decision"])
            expected_v = max(0.0, host["v"] + a * DT)
            if host["v"] + a * DT >= 0:
                expected_s = host["s"] + host["v"] * DT + 0.5 * a * DT * DT
            else:
                expected_s = host["s"] + host["v"] ** 2 / (2 * -a)
            worst_s = max(worst_s, abs(s_new - expected_s))
            worst_v = max(worst_v, abs(v_new - expected_v))
            worst_d = max(worst_d, abs(d_new - host["d"]))
            host["s"], host["v"] = s_new, v_new
            steps.append({"t": t, "accel": a, "decision": ref.get("decision"), "status": ref.get("status"),
                          "s": s_new, "v": v_new})
        # The scripted vehicles.
        leader["s"] += leader["v"] * DT
        left["s"] += left["v"] * DT
        merger["s"] += merger["v"] * DT
        if t >= 3.0 and merger["d"] < 0.0:
            merger["d"] = min(0.0, merger["d"] + WIDTH * DT / 3.0)
    fmu.terminate()
    fmu.freeInstance()
    shutil.rmtree(unzipdir, ignore_errors=True)
    del keep
    with open(args.out, "w") as f:
        json.dump({"scene": args.scene, "steps": steps, "decisions": sorted(decisions), "worst_s": worst_s,
                   "worst_v": worst_v, "worst_d": worst_d, "bad": bad_seen}, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
