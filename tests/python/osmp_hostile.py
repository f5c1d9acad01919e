"""A hostile OSMP importer: one bad input per run, each of which crashed
or fooled the FMU once. The scene is osmp_master.py's straight on-ramp;
the FMU drives the host vehicle (id 1). Steps 0-19 are good, step 20 is
the bad one, steps 21-29 are good again; the run prints one JSON line
with what each step returned.

    python osmp_hostile.py FMU CASE

A crash of the FMU is a crash of this process (the caller sees a signal,
not JSON).
"""

import ctypes
import json
import math
import mmap
import os
import shutil
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402
from osi3.osi_sensorview_pb2 import SensorView  # noqa: E402
from osi3.osi_trafficupdate_pb2 import TrafficUpdate  # noqa: E402
from osmp_master import DT, WIDTH, Frame, add_vehicle, lanes  # noqa: E402

BAD_STEP = 20
STEPS = 30
LIBC = ctypes.CDLL(None, use_errno=True)
LIBC.mmap.restype = ctypes.c_void_p
LIBC.mmap.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_long]
LIBC.mprotect.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int]


def halves(address):
    return ctypes.c_int32(address & 0xFFFFFFFF).value, ctypes.c_int32(address >> 32).value


def build_view(frame, road, t, host, case, k):
    view = SensorView()
    view.version.version_major, view.version.version_minor, view.version.version_patch = 3, 8, 0
    view.timestamp.seconds, view.timestamp.nanos = int(t), int(round((t - int(t)) * 1e9))
    view.host_vehicle_id.value = 1
    truth = view.global_ground_truth
    truth.host_vehicle_id.value = 1
    bad = k == BAD_STEP
    lanes_now = [type(lane)() for lane in road]
    for a, b in zip(lanes_now, road, strict=False):
        a.CopyFrom(b)
    if bad and case == "lane_1e308":
        lanes_now[0].classification.centerline[30].y = 1e308
    if bad and case == "self_intersecting":
        c = lanes_now[0].classification
        del c.centerline[:]
        for i in range(0, 361, 2):
            p = c.centerline.add()
            a = math.radians(i)
            p.x, p.y, p.z = 100.0 * math.sin(a) + 0.3 * i, 100.0 - 100.0 * math.cos(a), 0.0
    truth.lane.extend(lanes_now)
    o = add_vehicle(truth, frame, 1, host["s"], host["d"], host["v"], 1)
    if bad and case == "nan_pose":
        o.base.position.x = float("nan")
    if bad and case == "nan_speed":
        o.base.velocity.x = float("nan")
    add_vehicle(truth, frame, 2, host["s"] + 60.0, 0.0, 24.0, 1)
    add_vehicle(truth, frame, 3, host["s"] + 15.0, -WIDTH, 23.0, 100)
    if bad and case == "duplicate_ids":
        add_vehicle(truth, frame, 1, host["s"] + 30.0, WIDTH, 20.0, 2)
    if bad and case == "time_backwards":
        view.timestamp.seconds, view.timestamp.nanos = 0, 0
    if bad and case == "nanos_out_of_range":
        view.timestamp.nanos = 2_000_000_000
    if bad and case == "far_future":
        view.timestamp.seconds = 2**62
    return view.SerializeToString()


def main():
    fmu_path, case = sys.argv[1], sys.argv[2]
    md = read_model_description(fmu_path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipdir = extract(fmu_path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="hostile")
    result = {"case": case}
    dll = fmu.dll
    if case == "null_callbacks":
        dll.fmi2Instantiate.restype = ctypes.c_void_p
        dll.fmi2Instantiate.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p,
                                        ctypes.c_void_p, ctypes.c_int, ctypes.c_int]
        c = dll.fmi2Instantiate(b"x", 1, md.guid.encode(), b"file:///tmp", None, 0, 0)
        result["instance"] = c or 0
        print(json.dumps(result))
        return 0
    fmu.instantiate()
    if case == "debug_logging_null":
        dll.fmi2SetDebugLogging.restype = ctypes.c_int
        dll.fmi2SetDebugLogging.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_size_t, ctypes.c_void_p]
        result["status"] = dll.fmi2SetDebugLogging(fmu.component, 1, 5, None)
        names = (ctypes.c_char_p * 1)(b"noSuchCategory")
        result["unknown_category"] = dll.fmi2SetDebugLogging(fmu.component, 1, 1, ctypes.cast(names, ctypes.c_void_p))
        names = (ctypes.c_char_p * 1)(b"logEvents")
        result["known_category"] = dll.fmi2SetDebugLogging(fmu.component, 1, 1, ctypes.cast(names, ctypes.c_void_p))
        print(json.dumps(result))
        fmu.freeInstance()
        return 0
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    frame = Frame("straight")
    road = lanes(frame, 2, 0.0, 250.0)
    host = {"s": 90.0, "d": 0.0, "v": 25.0}
    page = mmap.PAGESIZE
    # Two pages, the second without access: a view placed at the end of
    # the first page whose size runs into the second.
    guard = LIBC.mmap(None, 2 * page, 3, 0x22, -1, 0)  # PROT_READ|WRITE, MAP_PRIVATE|ANONYMOUS
    assert guard not in (None, ctypes.c_void_p(-1).value)
    assert LIBC.mprotect(guard + page, page, 0) == 0
    steps = []
    keep = None
    for k in range(STEPS):
        t = k * DT
        data = build_view(frame, road, t, host, case, k)
        buf = ctypes.create_string_buffer(data, len(data))
        keep = buf
        address, size = ctypes.addressof(buf), len(data)
        if k == BAD_STEP:
            if case == "prot_none":
                tail = min(len(data), page - 16)
                ctypes.memmove(guard + page - tail, data, tail)
                address, size = guard + page - tail, len(data) + 64
            elif case == "address_1":
                address = 1
            elif case == "address_4096":
                address = 4096
            elif case == "deadbeef":
                address = (0xDEADBEEF << 32) | (address & 0xFFFFFFFF)
            elif case == "stale_lo":
                address = address & 0xFFFFFFFF
            elif case == "negative":
                size = -size
            elif case == "huge_size":
                size = 0x7FFFFFFF
        lo, hi = halves(address)
        fmu.setInteger([vr["OSMPSensorViewIn.base.lo"], vr["OSMPSensorViewIn.base.hi"],
                        vr["OSMPSensorViewIn.size"]], [lo, hi, size])
        # The C function itself: FMPy's doStep does not return the status.
        status = dll.fmi2DoStep(fmu.component, t, DT, 1)
        out_lo, out_hi, out_size = fmu.getInteger([vr["OSMPTrafficUpdateOut.base.lo"],
                                                   vr["OSMPTrafficUpdateOut.base.hi"],
                                                   vr["OSMPTrafficUpdateOut.size"]])
        raw = ctypes.string_at((out_hi & 0xFFFFFFFF) << 32 | (out_lo & 0xFFFFFFFF), out_size)
        update = TrafficUpdate()
        update.ParseFromString(raw)
        ours = [u for u in update.update if u.id.value == 1]
        row = {"k": k, "status": status, "updates": len(update.update), "ids": [u.id.value for u in update.update]}
        if ours:
            u = ours[0]
            row["pose"] = [u.base.position.x, u.base.position.y, u.base.orientation.yaw]
            row["speed"] = math.hypot(u.base.velocity.x, u.base.velocity.y)
            row["reference"] = list(u.source_reference[0].identifier) if u.source_reference else []
            s, _ = frame.project(u.base.position.x, u.base.position.y)
            host["s"] = s + u.base.dimension.length / 2 if u.base.HasField("dimension") else s + 2.25
            host["v"] = row["speed"]
        else:
            host["s"] += host["v"] * DT
        steps.append(row)
    del keep
    fmu.terminate()
    fmu.freeInstance()
    shutil.rmtree(unzipdir, ignore_errors=True)
    result["steps"] = steps
    print(json.dumps(result, allow_nan=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
