"""SUMO's per-step cost and TraCI / libsumo round trips on an on-ramp scene.

The scene: a 3-lane main road and an on-ramp joining it, N vehicles spread
along it (one in ten on the ramp, at most 9 there), all inserted at t = 0 at
20 m/s (SUMO refuses a vehicle whose insertion at that speed would be unsafe,
and then holds back every later one on the edge: at the vehicles' maximum
speed it inserted only 6 of them), default Krauss car-following and LC2013
lane changing, 0.1 s steps. The main road runs on long enough that no vehicle
leaves it before the measurement ends; the table reports how many vehicles
were in the network at the start and the end of the measured steps. For each
N it measures, after a warm-up:

- traci step: wall time of traci.simulationStep() (SUMO's step plus the TraCI
  socket round trip, Python client);
- traci call: wall time of one traci.vehicle.getSpeed() (a bare round trip);
- libsumo step: wall time of libsumo.simulationStep() (in process, no socket).
"""

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time

import sumolib  # noqa: F401  (checks the install)

SPACING_M = 45.0
DEPART_SPEED = 20.0


def write_network(d, main_len):
    nodes = f"""<nodes>
  <node id="A" x="0" y="0"/>
  <node id="J" x="1000" y="0"/>
  <node id="B" x="{main_len}" y="0"/>
  <node id="R" x="600" y="-80"/>
</nodes>"""
    edges = """<edges>
  <edge id="main_in" from="A" to="J" numLanes="3" speed="33.3"/>
  <edge id="ramp" from="R" to="J" numLanes="1" speed="25"/>
  <edge id="main_out" from="J" to="B" numLanes="3" speed="33.3"/>
</edges>"""
    with open(os.path.join(d, "n.nod.xml"), "w") as f:
        f.write(nodes)
    with open(os.path.join(d, "n.edg.xml"), "w") as f:
        f.write(edges)
    net = os.path.join(d, "n.net.xml")
    netconvert = os.path.join(os.environ["SUMO_HOME"], "bin", "netconvert")
    subprocess.run([netconvert, "-n", os.path.join(d, "n.nod.xml"), "-e", os.path.join(d, "n.edg.xml"),
                    "-o", net, "--no-warnings"], check=True, stdout=subprocess.DEVNULL)
    routes = """<routes>
  <vType id="car" length="4.8" minGap="2" accel="1.4" decel="2" sigma="0"/>
  <route id="r_main" edges="main_out"/>
  <route id="r_ramp" edges="ramp main_out"/>
</routes>"""
    rou = os.path.join(d, "n.rou.xml")
    with open(rou, "w") as f:
        f.write(routes)
    return net, rou


RAMP_SPACING_M = 30.0
RAMP_SLOTS = 9  # on the 355 m ramp at 30 m spacing, each able to stop before the junction at 20 m/s


def write_vehicles(d, n):
    """One in ten on the ramp (at most RAMP_SLOTS), the rest on the main road,
    all departing at t = 0 where they stand."""
    mergers = min(n // 10, RAMP_SLOTS)
    main = n - mergers
    rows = [f'  <vehicle id="m{k}" type="car" route="r_main" depart="0" departLane="{k % 3}" '
            f'departPos="{20 + (k // 3) * SPACING_M}" departSpeed="{DEPART_SPEED}"/>' for k in range(main)]
    rows += [f'  <vehicle id="r{k}" type="car" route="r_ramp" depart="0" departLane="0" '
             f'departPos="{10 + RAMP_SPACING_M * k}" departSpeed="{DEPART_SPEED}"/>' for k in range(mergers)]
    path = os.path.join(d, f"v{n}.rou.xml")
    with open(path, "w") as f:
        f.write("<routes>\n" + "\n".join(rows) + "\n</routes>\n")
    return path


def pct(xs, q):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))]


def summary(xs):
    return {"p50_us": pct(xs, 0.5) * 1e6, "p99_us": pct(xs, 0.99) * 1e6, "max_us": max(xs) * 1e6,
            "mean_us": statistics.fmean(xs) * 1e6}


def run(api, net, rou, n, steps, warmup, use_traci):
    vehicles = write_vehicles(os.path.dirname(rou), n)
    cmd = ["sumo", "-n", net, "-r", f"{rou},{vehicles}", "--step-length", "0.1", "--no-step-log", "true",
           "--no-warnings", "true", "--collision.action", "none", "--begin", "0",
           "--error-log", os.devnull]
    if use_traci:
        binary = os.path.join(os.environ["SUMO_HOME"], "bin", "sumo")
        api.start([binary] + cmd[1:], stdout=subprocess.DEVNULL)
    else:
        api.start(cmd)
    for _ in range(warmup):
        api.simulationStep()
    at_start = api.vehicle.getIDCount()
    step_t, call_t = [], []
    probe = "m0" if n > 1 else None
    for _ in range(steps):
        t0 = time.perf_counter()
        api.simulationStep()
        step_t.append(time.perf_counter() - t0)
        if use_traci and probe:
            t0 = time.perf_counter()
            api.vehicle.getSpeed(probe)
            call_t.append(time.perf_counter() - t0)
    vehicles = (at_start, api.vehicle.getIDCount())
    api.close()
    return step_t, call_t, vehicles


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--agents", default="1,20,100,1000,4000")
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--json")
    a = p.parse_args()
    import libsumo
    import traci
    counts = [int(x) for x in a.agents.split(",")]
    warmup = max(100, a.steps // 10)
    # Room for the frontmost vehicle to drive at the 33.3 m/s limit through
    # the warm-up and the measurement.
    run_m = 1.2 * 33.3 * 0.1 * (warmup + a.steps)
    longest = int(1000 + (max(counts) / 3 + 10) * SPACING_M + run_m + 500)
    with tempfile.TemporaryDirectory(prefix="mrldm-sumo-") as d:
        net, rou = write_network(d, longest)
        runs = []
        print(f"{'agents':>6} | {'traci step p50 us':>17} {'p99':>9} | {'traci call p50 us':>17} | {'libsumo step p50 us':>19} {'p99':>9} | vehicles (start, end)")
        for n in counts:
            ts, tc, veh = run(traci, net, rou, n, a.steps, warmup, True)
            ls, _, _ = run(libsumo, net, rou, n, a.steps, warmup, False)
            r = {"agents": n, "vehicles_at_start": veh[0], "vehicles_at_end": veh[1], "steps": a.steps,
                 "traci_step": summary(ts),
                 "traci_call": summary(tc) if tc else None, "libsumo_step": summary(ls)}
            runs.append(r)
            call = f"{r['traci_call']['p50_us']:17.1f}" if tc else f"{'-':>17}"
            print(f"{n:>6} | {r['traci_step']['p50_us']:17.1f} {r['traci_step']['p99_us']:9.1f} | {call} | "
                  f"{r['libsumo_step']['p50_us']:19.1f} {r['libsumo_step']['p99_us']:9.1f} | {veh[0]}, {veh[1]}")
    machine = {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
               "python": sys.version.split()[0], "sumo": traci.__version__ if hasattr(traci, "__version__") else "1.28.0"}
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"machine": machine, "runs": runs}, f, indent=2)


if __name__ == "__main__":
    main()
