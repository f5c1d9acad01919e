"""Example on-ramp scenarios, written as SUMO plain XML and built with
``netconvert``: a user's first run, and the networks the tests use.

Each is a main road, an on-ramp joining it at a junction, a merge edge
whose rightmost lane is the acceleration lane (it has no connection onward),
and the main road after the merge. They differ in what a host must not
assume: the number of main lanes, the acceleration lane's length, where
the merge lies and which way the road runs (``ramp3`` is rotated, offset
from the origin and curved). ``weave2`` is a weave: the on-ramp's lane
runs on as an auxiliary lane that ends at an off-ramp, so some ramp
vehicles merge and some leave, and some main-road vehicles cross it to
leave. ``junction2`` has no acceleration lane: the ramp joins the main
road's rightmost lane at the junction, where it yields (netconvert's
result for a ramp imported without ``--ramps.guess``). ``corridor4`` is a
5 km corridor with all of them: an acceleration lane on the right, one on
the left, a weave to an off-ramp and a ramp that joins at a junction.
"""

import math
import os
import shutil
import subprocess
from typing import Any

# name: (main lanes, acceleration lane length m, rotation deg, origin, curve m, demand veh/h main, ramp)
SCENARIOS: dict[str, dict[str, Any]] = {
    "ramp2": dict(lanes=2, acc_m=250.0, angle=0.0, origin=(0.0, 0.0), bend_m=0.0, main_vph=2400, ramp_vph=500),
    "ramp3": dict(lanes=3, acc_m=120.0, angle=35.0, origin=(5000.0, -3000.0), bend_m=40.0, main_vph=3600, ramp_vph=600),
    # A weave: a fifth of the ramp's and of the main road's vehicles leave by the off-ramp.
    # A junction merge: the ramp's lane and the right main lane feed one lane.
    "junction2": dict(
        lanes=2, acc_m=300.0, angle=0.0, origin=(0.0, 0.0), bend_m=0.0, main_vph=1600, ramp_vph=700, junction=True
    ),
    "weave2": dict(
        lanes=2, acc_m=300.0, angle=0.0, origin=(0.0, 0.0), bend_m=0.0, main_vph=3000, ramp_vph=900, exit_share=0.2
    ),
    # Four merges along two main lanes: right, left, a weave, a junction.
    "corridor4": dict(lanes=2, corridor=True, main_vph=1800, ramp_vph=300, exit_share=0.2),
}

# Heterogeneous drivers: car-following and LC2013 cooperation differ.
VTYPES = [
    (
        "calm",
        'accel="2.0" decel="4.0" sigma="0.3" tau="1.4" lcCooperative="1.0" lcCooperativeSpeed="1.0" speedFactor="0.95"',
    ),
    (
        "typical",
        'accel="2.6" decel="4.5" sigma="0.5" tau="1.0" lcCooperative="0.7" lcCooperativeSpeed="0.7" speedFactor="1.0"',
    ),
    (
        "hurried",
        'accel="3.0" decel="5.0" sigma="0.6" tau="0.8" lcCooperative="0.3" lcCooperativeSpeed="0.2" speedFactor="1.1"',
    ),
]


def tool(name: str) -> str:
    """A SUMO executable (``netconvert``, ``sumo``, ``sumo-gui``): on the
    PATH, else in the installed ``eclipse-sumo`` package."""
    found = shutil.which(name)
    if found:
        return found
    try:
        import sumo  # type: ignore[import-untyped]  # eclipse-sumo ships no types

        path = os.path.join(str(sumo.SUMO_HOME), "bin", name)
        if os.path.exists(path):
            return path
    except ImportError:
        pass
    raise FileNotFoundError(f"{name}: not on PATH and no eclipse-sumo package (pip install eclipse-sumo==1.28.0)")


def _xy(x: float, y: float, angle: float, origin: tuple[float, float]) -> tuple[float, float]:
    a = math.radians(angle)
    return origin[0] + x * math.cos(a) - y * math.sin(a), origin[1] + x * math.sin(a) + y * math.cos(a)


def write(
    name: str,
    out_dir: str,
    netconvert: str | None = None,
    demand_scale: float = 1.0,
    end_s: float = 3600,
    params: dict[str, Any] | None = None,
    vehicles: list[tuple[str, int | str, float]] | None = None,
) -> str:
    """Writes scenario ``name`` into ``out_dir`` and builds its network;
    returns the path of its ``.sumocfg``. ``params`` overrides the
    scenario's entries (and ``main_len``, ``out_len``: the main road's
    length before and after the merge, m); ``vehicles``, a list of
    (route, lane, position) inserted at t = 0, replaces the flows."""
    p = {**SCENARIOS[name], "main_len": 1200.0, "out_len": 1200.0, **(params or {})}
    os.makedirs(out_dir, exist_ok=True)
    if p.get("corridor"):
        return _write_corridor(name, out_dir, p, netconvert, demand_scale, end_s)
    ang, org = p["angle"], p["origin"]

    def pt(x: float, y: float) -> str:
        px, py = _xy(x, y, ang, org)
        return f"{px:.2f},{py:.2f}"

    L = p["main_len"]
    nodes = {
        "A": (-L, 0.0),
        "J1": (0.0, 0.0),
        "J2": (p["acc_m"], 0.0),
        "B": (p["acc_m"] + p["out_len"], 0.0),
        "R": (-400.0, -60.0),
    }
    weave = p.get("exit_share", 0.0) > 0.0
    junction = bool(p.get("junction", False))
    # The merge edge's lanes: the main lanes, and the acceleration (or
    # auxiliary) lane to their right unless the ramp joins at the junction.
    shift = 0 if junction else 1
    if weave:
        nodes["X"] = (p["acc_m"] + 400.0, -80.0)
    with open(os.path.join(out_dir, f"{name}.nod.xml"), "w") as f:
        f.write("<nodes>\n")
        for k, (x, y) in nodes.items():
            X, Y = _xy(x, y, ang, org)
            f.write(f'  <node id="{k}" x="{X:.2f}" y="{Y:.2f}"/>\n')
        f.write("</nodes>\n")
    n = p["lanes"]
    bend = p["bend_m"]
    # The main road upstream bends sideways by bend_m over its length (a curve).
    main_shape = " ".join(pt(-L + L / 12.0 * k, bend * math.sin(math.pi * k / 12.0)) for k in range(13))
    with open(os.path.join(out_dir, f"{name}.edg.xml"), "w") as f:
        f.write("<edges>\n")
        main_priority = ' priority="3"' if junction else ""
        f.write(
            f'  <edge id="main_in" from="A" to="J1" numLanes="{n}" speed="33.33"{main_priority} shape="{main_shape}"/>\n'
        )
        # Where the ramp joins at the junction, the main road has the right of way.
        ramp_priority = ' priority="1"' if junction else ""
        f.write(f'  <edge id="ramp" from="R" to="J1" numLanes="1" speed="25"{ramp_priority}/>\n')
        f.write(f'  <edge id="merge" from="J1" to="J2" numLanes="{n + shift}" speed="33.33"{main_priority}/>\n')
        f.write(f'  <edge id="main_out" from="J2" to="B" numLanes="{n}" speed="33.33"/>\n')
        if weave:
            f.write('  <edge id="exit" from="J2" to="X" numLanes="1" speed="25"/>\n')
        f.write("</edges>\n")
    with open(os.path.join(out_dir, f"{name}.con.xml"), "w") as f:
        f.write("<connections>\n")
        f.write('  <connection from="ramp" to="merge" fromLane="0" toLane="0"/>\n')
        for i in range(n):
            f.write(f'  <connection from="main_in" to="merge" fromLane="{i}" toLane="{i + shift}"/>\n')
            f.write(f'  <connection from="merge" to="main_out" fromLane="{i + shift}" toLane="{i}"/>\n')
        if weave:
            f.write('  <connection from="merge" to="exit" fromLane="0" toLane="0"/>\n')
        f.write("</connections>\n")
    _netconvert(name, out_dir, netconvert)
    share = 1.0 / len(VTYPES)
    with open(os.path.join(out_dir, f"{name}.rou.xml"), "w") as f:
        f.write("<routes>\n")
        for vt, attrs in VTYPES:
            f.write(f'  <vType id="{vt}" length="4.8" width="1.9" maxSpeed="36" {attrs}/>\n')
        f.write('  <route id="r_main" edges="main_in merge main_out"/>\n')
        f.write('  <route id="r_ramp" edges="ramp merge main_out"/>\n')
        if weave:
            f.write('  <route id="r_main_exit" edges="main_in merge exit"/>\n')
            f.write('  <route id="r_ramp_exit" edges="ramp merge exit"/>\n')
        for i, (route, lane, pos) in enumerate(vehicles or []):
            vt = VTYPES[i % len(VTYPES)][0]
            f.write(
                f'  <vehicle id="v{i}" type="{vt}" route="{route}" depart="0" departLane="{lane}" '
                f'departPos="{pos:.1f}" departSpeed="20"/>\n'
            )
        stay = 1.0 - p.get("exit_share", 0.0)
        for vt, _ in VTYPES if vehicles is None else []:
            flows = [("main", "r_main", p["main_vph"] * stay), ("ramp", "r_ramp", p["ramp_vph"] * stay)]
            if weave:
                flows += [
                    ("main_exit", "r_main_exit", p["main_vph"] * (1.0 - stay)),
                    ("ramp_exit", "r_ramp_exit", p["ramp_vph"] * (1.0 - stay)),
                ]
            for flow, route, vph in flows:
                rate = vph * share * demand_scale / 3600.0
                # Poisson arrivals (exponential headways), so the seed changes the demand too.
                f.write(
                    f'  <flow id="{flow}_{vt}" type="{vt}" route="{route}" begin="0" end="{end_s}" '
                    f'period="exp({rate:.6f})" departLane="best" departSpeed="desired"/>\n'
                )
        f.write("</routes>\n")
    return write_sumocfg(os.path.join(out_dir, f"{name}.sumocfg"), f"{name}.net.xml", f"{name}.rou.xml")


def _netconvert(name: str, out_dir: str, netconvert: str | None) -> None:
    subprocess.run(
        [
            netconvert or tool("netconvert"),
            "-n",
            f"{name}.nod.xml",
            "-e",
            f"{name}.edg.xml",
            "-x",
            f"{name}.con.xml",
            "-o",
            f"{name}.net.xml",
            "--no-warnings",
            "true",
            "--offset.disable-normalization",
            "true",
        ],
        cwd=out_dir,
        check=True,
        stdout=subprocess.DEVNULL,
    )


def _write_corridor(
    name: str, out_dir: str, p: dict[str, Any], netconvert: str | None, demand_scale: float, end_s: float
) -> str:
    """``corridor4``: two main lanes from x = -1200 to 5200 m with, in turn,
    an acceleration lane on the right (ramp ``r1``, 0 to 250 m), one on the
    left (``r2``, 1000 to 1250 m), a weave (``r3``'s lane runs on from 2000
    to 2300 m and leaves by ``exit``) and a ramp that joins at a junction
    (``r4``, at 3000 m, of lower priority)."""
    nodes = {
        "A": (-1200.0, 0.0),
        "J1": (0.0, 0.0),
        "J2": (250.0, 0.0),
        "J3": (1000.0, 0.0),
        "J4": (1250.0, 0.0),
        "J5": (2000.0, 0.0),
        "J6": (2300.0, 0.0),
        "J7": (3000.0, 0.0),
        "B": (5200.0, 0.0),
        "R1": (-400.0, -60.0),
        "R2": (600.0, 60.0),
        "R3": (1600.0, -60.0),
        "R4": (2600.0, -60.0),
        "X": (2700.0, -80.0),
    }
    n = p["lanes"]
    # (id, from, to, lanes, priority)
    edges = [
        ("main_in", "A", "J1", n, 3),
        ("acc1", "J1", "J2", n + 1, 3),
        ("m2", "J2", "J3", n, 3),
        ("acc2", "J3", "J4", n + 1, 3),
        ("m3", "J4", "J5", n, 3),
        ("weave", "J5", "J6", n + 1, 3),
        ("m4", "J6", "J7", n, 3),
        ("main_out", "J7", "B", n, 3),
        ("r1", "R1", "J1", 1, 1),
        ("r2", "R2", "J3", 1, 1),
        ("r3", "R3", "J5", 1, 1),
        ("r4", "R4", "J7", 1, 1),
        ("exit", "J6", "X", 1, 1),
    ]
    cons = [("r1", "acc1", 0, 0), ("r2", "acc2", 0, n), ("r3", "weave", 0, 0), ("r4", "main_out", 0, 0)]
    cons += [("weave", "exit", 0, 0)]
    for i in range(n):
        cons += [("main_in", "acc1", i, i + 1), ("acc1", "m2", i + 1, i), ("m2", "acc2", i, i)]
        cons += [("acc2", "m3", i, i), ("m3", "weave", i, i + 1), ("weave", "m4", i + 1, i)]
        cons += [("m4", "main_out", i, i)]
    with open(os.path.join(out_dir, f"{name}.nod.xml"), "w") as f:
        f.write("<nodes>\n")
        for k, (x, y) in nodes.items():
            f.write(f'  <node id="{k}" x="{x:.2f}" y="{y:.2f}"/>\n')
        f.write("</nodes>\n")
    with open(os.path.join(out_dir, f"{name}.edg.xml"), "w") as f:
        f.write("<edges>\n")
        for eid, a, b, lanes, prio in edges:
            speed = "33.33" if prio == 3 else "25"
            f.write(f'  <edge id="{eid}" from="{a}" to="{b}" numLanes="{lanes}" speed="{speed}" priority="{prio}"/>\n')
        f.write("</edges>\n")
    with open(os.path.join(out_dir, f"{name}.con.xml"), "w") as f:
        f.write("<connections>\n")
        for a, b, fl, tl in cons:
            f.write(f'  <connection from="{a}" to="{b}" fromLane="{fl}" toLane="{tl}"/>\n')
        f.write("</connections>\n")
    _netconvert(name, out_dir, netconvert)
    main = "main_in acc1 m2 acc2 m3 weave m4 main_out"
    routes = {
        "r_main": main,
        "r_main_exit": "main_in acc1 m2 acc2 m3 weave exit",
        "r_r1": "r1 " + main.split(" ", 1)[1],
        "r_r2": "r2 acc2 m3 weave m4 main_out",
        "r_r3": "r3 weave m4 main_out",
        "r_r3_exit": "r3 weave exit",
        "r_r4": "r4 main_out",
    }
    x = p["exit_share"]
    m, r = p["main_vph"] * demand_scale, p["ramp_vph"] * demand_scale
    flows = [("main", "r_main", m * (1 - x)), ("main_exit", "r_main_exit", m * x)]
    flows += [("r1", "r_r1", r), ("r2", "r_r2", r), ("r3", "r_r3", r * (1 - x)), ("r3_exit", "r_r3_exit", r * x)]
    flows += [("r4", "r_r4", r)]
    share = 1.0 / len(VTYPES)
    with open(os.path.join(out_dir, f"{name}.rou.xml"), "w") as f:
        f.write("<routes>\n")
        for vt, attrs in VTYPES:
            f.write(f'  <vType id="{vt}" length="4.8" width="1.9" maxSpeed="36" {attrs}/>\n')
        for rid, route in routes.items():
            f.write(f'  <route id="{rid}" edges="{route}"/>\n')
        for vt, _ in VTYPES:
            for flow, route, vph in flows:
                rate = vph * share / 3600.0
                f.write(
                    f'  <flow id="{flow}_{vt}" type="{vt}" route="{route}" begin="0" end="{end_s}" '
                    f'period="exp({rate:.6f})" departLane="best" departSpeed="desired"/>\n'
                )
        f.write("</routes>\n")
    return write_sumocfg(os.path.join(out_dir, f"{name}.sumocfg"), f"{name}.net.xml", f"{name}.rou.xml")


def write_sumocfg(path: str, net: str, routes: str) -> str:
    """Writes a SUMO configuration of network ``net`` and ``routes`` (paths as
    SUMO should read them, relative to ``path`` or absolute): 0.1 s steps,
    3 s lane changes. Returns ``path``."""
    with open(path, "w") as f:
        f.write(f"""<configuration>
  <input><net-file value="{net}"/><route-files value="{routes}"/></input>
  <time><step-length value="0.1"/></time>
  <processing><lanechange.duration value="3"/></processing>
</configuration>
""")
    return path
