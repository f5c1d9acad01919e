"""The SUMO host: SUMO drives the scene, mrldm drives the lags.

Each step (docs/SUMO.md, "One step"):

1. SUMO advances one step (libsumo in process, or TraCI to a ``sumo`` or
   ``sumo-gui`` process: the same calls).
2. One context subscription around each merge's junction returns every
   vehicle near the merges with the variables the wire needs.
3. Vehicles on the road (``network.Road``: every merge of the network in
   one frame) within the zone become agents: ramp vehicles (and vehicles
   still moving over from a ramp) ``MERGING``; main-lane vehicles
   ``CONTROLLED``; a weave's vehicles bound for its exit ``CONTROLLED`` on
   its auxiliary lane.
4. The snapshot goes to ``mrldm serve`` with a deadline; the answer's
   accelerations are applied with ``vehicle.setAcceleration(id, a, dt)``
   for one step, to the lags (vehicles reacting to a merger) or, with
   ``apply="all"``, to every controlled vehicle. SUMO's safe-speed checks
   stay on (the default speed mode), so an answer can never drive a vehicle
   into its leader, unless ``speed_mode`` sets another mode on the
   commanded vehicles (30: all but the safe-speed check, to measure what
   that check takes from the commands). Everyone else, and every vehicle
   on a step without an answer, is driven by SUMO as usual; a vehicle
   leaving the zone is simply not commanded again, and continues from its
   current speed.
"""

import ctypes
import math
import time
from types import ModuleType
from typing import Any, NamedTuple, cast

import mrldm as ipc
import numpy as np
import traci.constants as tc
from numpy.typing import DTypeLike

from .network import Ramp, Road

# SUMO's Python API (libsumo or traci) ships no types.
Sim = Any
# (SUMO id, flags, wire lane, s, d, v, length) of one agent.
Meta = tuple[str, int, int, float, float, float, float]


class Row(NamedTuple):
    """One vehicle of the zone at one step (a row of zone.csv)."""

    t: float
    vehicle: str
    #: "merging" (MERGING on the wire) or "main".
    kind: str
    lane: int
    #: Front bumper along the frame, m.
    s: float
    d: float
    v: float
    length: float
    #: The lag decision answered this step, "" when none.
    decision: str


VARS = [
    tc.VAR_LANE_ID,
    tc.VAR_LANEPOSITION,
    tc.VAR_LANEPOSITION_LAT,
    tc.VAR_SPEED,
    tc.VAR_ACCELERATION,
    tc.VAR_LENGTH,
    tc.VAR_WIDTH,
]

# The numpy view of ipc.AgentState (same layout; checked at import).
_AGENT_SPEC: dict[str, Any] = {
    "names": [f[0] for f in ipc.AgentState._fields_],
    "formats": ["<u8", "<i4", "<u4", "<u4", "<u4", "<f8", "<f8", "<f8", "<f8", "<f8", "<f8"],
    "offsets": [getattr(ipc.AgentState, f[0]).offset for f in ipc.AgentState._fields_],
    "itemsize": ctypes.sizeof(ipc.AgentState),
}
AGENT_DTYPE: np.dtype[Any] = np.dtype(cast(DTypeLike, _AGENT_SPEC))
assert AGENT_DTYPE.itemsize == ctypes.sizeof(ipc.AgentState)

# The numpy view of ipc.AgentCommand, and the positions of its fields in a
# ``tolist()`` tuple.
_COMMAND_SPEC: dict[str, Any] = {
    "names": ["id", "accel_mps2", "probabilities", "decision", "status", "merger_id"],
    "formats": ["<u8", "<f8", ("<f8", (4,)), "<u4", "<u4", "<u8"],
    "offsets": [getattr(ipc.AgentCommand, f[0]).offset for f in ipc.AgentCommand._fields_],
    "itemsize": ctypes.sizeof(ipc.AgentCommand),
}
COMMAND_DTYPE: np.dtype[Any] = np.dtype(cast(DTypeLike, _COMMAND_SPEC))
assert COMMAND_DTYPE.itemsize == ctypes.sizeof(ipc.AgentCommand)
C_ACCEL, C_PROBS, C_DECISION, C_STATUS, C_MERGER = 1, 2, 3, 4, 5
# Lag decisions by code ("none" is no lag decision).
DECISION_NAMES = {code: name for code, name in ipc.DECISIONS.items() if name != "none"}

# Decision colours (RGBA) for sumo-gui: the kit's, as every mrldm picture
# draws them.
COLOURS = {name: (*rgb, 255) for name, rgb in ipc.DECISION_RGB.items() if name != "none"}
NEUTRAL = (*ipc.DECISION_RGB["none"], 255)
# A lane change counts as complete when the vehicle is this close to its
# lane's centre, m.
LANE_CHANGE_DONE_M = 0.1


def sumo_module(traci: bool) -> ModuleType:
    """libsumo (in process) or traci (a socket to sumo or sumo-gui)."""
    if traci:
        import traci as sim
    else:
        import libsumo as sim
    return cast(ModuleType, sim)


class Counters(dict[str, int]):
    """Named counts, zero by default."""

    def __missing__(self, key: str) -> int:
        return 0


class SumoHost:
    """One SUMO run, optionally paired with a service through ``client``.

    ``client`` is an ``mrldm.Host`` (None: SUMO alone, the same
    observation and bookkeeping without commands)."""

    def __init__(
        self,
        sim: Sim,
        road: Road,
        client: ipc.Host | None = None,
        profile: int = 0,
        deadline_s: float = 0.005,
        upstream_m: float = 400.0,
        downstream_m: float = 200.0,
        apply: str = "lags",
        record_every: int = 1,
        speed_mode: int | None = None,
    ) -> None:
        self.sim = sim
        self.road = road
        self.client = client
        self.profile = profile
        self.deadline_s = deadline_s
        self.apply_all = apply == "all"
        # SUMO's speed mode for the vehicles mrldm commands (None: SUMO's
        # default, 31, safe speed included), set once per vehicle.
        self.speed_mode = speed_mode
        self.speed_mode_set: set[str] = set()
        self.record_every = max(1, record_every)
        self.dt: float = sim.simulation.getDeltaT()
        # One context subscription per merge junction, wide enough for its
        # ramp's zone (a junction several ramps share is subscribed once).
        radii: dict[str, float] = {}
        for r in road.ramps:
            radius = upstream_m + (r.end_s - r.start_s) + downstream_m + 50.0
            radii[r.junction] = max(radii.get(r.junction, 0.0), radius)
        for junction, radius in radii.items():
            sim.junction.subscribeContext(junction, tc.CMD_GET_VEHICLE_VARIABLE, radius, VARS)
        self.junctions = list(radii)
        self.ids: dict[str, int] = {}  # SUMO id -> wire id
        self.names: dict[int, str] = {}  # wire id -> SUMO id
        self.merging: dict[
            str, int
        ] = {}  # SUMO id -> ramp lane id, for those that entered from a ramp and have not finished
        self.ramp_of: dict[str, int] = {}  # SUMO id -> the ramp lane id it was first seen merging from
        self.merged_at: dict[str, tuple[float, float]] = {}  # SUMO id -> (t, s) of the end of its lane change
        self.ramp_seen: dict[str, float] = {}  # SUMO id -> first time on a ramp
        # SUMO ids on a ramp lane whose route leaves by a weave's exit
        # (True) or goes on along the road (False), asked once per vehicle.
        self.leaving: dict[str, bool] = {}
        self.leaving_from: dict[str, int] = {}  # SUMO id -> the ramp lane id it left the road from
        self.decision: dict[str, str] = {}  # SUMO id -> decision name in force
        self.counts = Counters()
        self.timing: dict[str, list[float]] = {"sumo": [], "host": [], "service": []}
        self.rows: list[Row] = []  # every zone vehicle at every recorded step
        self.commands: list[dict[str, Any]] = []  # controlled vehicles' answers
        self.lead_header = ipc.SnapshotHeader()
        self.out = np.zeros(256, dtype=COMMAND_DTYPE)
        self._lanes()
        self.step_index = 0
        self.collisions: set[tuple[str, str]] = set()

    def _lanes(self) -> None:
        h = self.lead_header
        h.lane_count = len(self.road.lanes)
        kinds = {"main": ipc.LANE_MAIN, "ramp": ipc.LANE_RAMP, "auxiliary": ipc.LANE_AUXILIARY}
        for k, lane in enumerate(self.road.lanes):
            w = h.lanes[k]
            w.id = lane.id
            w.kind = kinds[lane.kind]
            w.merges_into = lane.merges_into
            w.center_d_m = lane.center_d
            w.width_m = lane.width
            w.start_s_m = lane.start_s if lane.kind != "main" else 0.0
            w.end_s_m = lane.end_s if lane.kind != "main" else 0.0

    def _leaves(self, vid: str, ramp: Ramp) -> bool:
        """Whether vehicle ``vid``, on ``ramp``'s lane, leaves by a weave's
        exit rather than merging (its route, asked once)."""
        leaving = self.leaving.get(vid)
        if leaving is None:
            leaving = self.leaving[vid] = ramp.leaves(self.sim.vehicle.getRoute(vid))
            if leaving:
                self.leaving_from[vid] = ramp.lane_id
        return leaving

    def wire_id(self, vid: str) -> int:
        n = self.ids.get(vid)
        if n is None:
            n = self.ids[vid] = len(self.ids) + 1
            self.names[n] = vid
        return n

    def _results(self) -> dict[str, Any]:
        """This step's vehicles of every subscription, each once."""
        if len(self.junctions) == 1:
            return cast(dict[str, Any], self.sim.junction.getContextSubscriptionResults(self.junctions[0]))
        out: dict[str, Any] = {}
        for j in self.junctions:
            out.update(self.sim.junction.getContextSubscriptionResults(j))
        return out

    def observe(self) -> tuple[np.ndarray[Any, np.dtype[Any]], list[Meta]]:
        """The agents of this step (a numpy array of AgentState) and, in the
        same order, (SUMO id, flags, wire lane, s, d, v, length) per agent."""
        results = self._results()
        road = self.road
        lane_map, lanes, zone = road.lane_map, road.lanes, road.zone
        now = self.sim.simulation.getTime()
        meta: list[Meta] = []
        rows: list[tuple[Any, ...]] = []
        for vid, r in results.items():
            m = lane_map.get(r[tc.VAR_LANE_ID])
            if m is None:
                continue
            lane = lanes[m[0]]
            s = m[1] + r[tc.VAR_LANEPOSITION]
            lo, hi = zone[m[0]]
            if not lo <= s <= hi:
                continue
            lat = r[tc.VAR_LANEPOSITION_LAT]
            d = lane.center_d + lat
            if lane.kind != "main":
                ramp = road.ramp(lane.id)
                if ramp is not None and self._leaves(vid, ramp):
                    # Bound for the weave's exit: its auxiliary lane's through traffic.
                    flags = ipc.CONTROLLED if lane.kind == "auxiliary" else 0
                else:
                    if vid not in self.merging:
                        self.merging[vid] = lane.id
                        self.ramp_of.setdefault(vid, lane.id)
                        self.ramp_seen.setdefault(vid, now)
                    flags = ipc.MERGING
                lane_id = lane.id
            elif vid in self.merging and abs(lat) > LANE_CHANGE_DONE_M:
                flags, lane_id = ipc.MERGING, self.merging[vid]  # still moving over
            else:
                if vid in self.merging:
                    del self.merging[vid]
                    self.merged_at[vid] = (now, s)
                flags, lane_id = ipc.CONTROLLED, lane.id
            v, length = r[tc.VAR_SPEED], r[tc.VAR_LENGTH]
            meta.append((vid, flags, lane_id, s, d, v, length))
            rows.append(
                (
                    self.wire_id(vid),
                    lane_id,
                    flags,
                    self.profile,
                    0,
                    s,
                    d,
                    v,
                    r[tc.VAR_ACCELERATION],
                    length,
                    r[tc.VAR_WIDTH],
                )
            )
        agents = np.array(rows, dtype=AGENT_DTYPE) if rows else np.zeros(0, dtype=AGENT_DTYPE)
        return agents, meta

    def step(self) -> None:
        """One SUMO step with its mrldm exchange."""
        t0 = time.perf_counter()
        self.sim.simulationStep()
        t1 = time.perf_counter()
        self.counts["teleports"] += self.sim.simulation.getStartingTeleportNumber()
        for c in self.sim.simulation.getCollisions():
            self.collisions.add((min(c.collider, c.victim), max(c.collider, c.victim)))
        agents, meta = self.observe()
        t = self.sim.simulation.getTime()
        answered = 0
        service_s = 0.0
        if self.client is not None:
            h = self.lead_header
            h.sequence = self.step_index + 1
            h.time_s = t
            h.dt_s = self.dt
            if len(self.out) < len(agents):
                self.out = np.zeros(2 * len(agents), dtype=COMMAND_DTYPE)
            ts = time.perf_counter()
            try:
                header, answered = self.client.step_into(h, agents, self.deadline_s, self.out)
                service_s = time.perf_counter() - ts
                # Held as a whole (agent faults and over-capacity leave the
                # other agents' answers valid; each agent's status says which).
                if header.status & ipc.HELD_SNAPSHOT:
                    # The whole snapshot was refused or held: SUMO drives.
                    self.counts["snapshot_not_ok"] += 1
                    answered = 0
            except ipc.Timeout:
                service_s = time.perf_counter() - ts
                self.counts["timeouts"] += 1
        self.apply(meta, answered, t)
        t2 = time.perf_counter()
        self.timing["sumo"].append(t1 - t0)
        self.timing["service"].append(service_s)
        self.timing["host"].append(t2 - t1 - service_s)
        self.step_index += 1

    def apply(self, meta: list[Meta], answered: int, t: float) -> None:
        """Applies the first ``answered`` commands of ``self.out`` (one per
        controlled agent, in snapshot order) and keeps the records."""
        record = self.step_index % self.record_every == 0
        cmds = self.out[:answered].tolist() if answered else []
        k = 0
        for vid, flags, lane_id, s, d, v, length in meta:
            decision = ""
            if flags & ipc.CONTROLLED:
                self.counts["controlled_agent_steps"] += 1
                c = cmds[k] if k < answered else None
                k += 1
                if c is None:
                    if self.client is not None:
                        self.counts["unanswered_agent_steps"] += 1
                elif c[C_STATUS] != 0:
                    self.counts["not_ok_agent_steps"] += 1
                else:
                    decision = DECISION_NAMES.get(c[C_DECISION], "")
                    lag = c[C_MERGER] != ipc.NO_MERGER
                    accel = c[C_ACCEL]
                    if (lag or self.apply_all) and math.isfinite(accel):
                        if self.speed_mode is not None and vid not in self.speed_mode_set:
                            self.sim.vehicle.setSpeedMode(vid, self.speed_mode)
                            self.speed_mode_set.add(vid)
                        self.sim.vehicle.setAcceleration(vid, accel, self.dt)
                        self.counts["commands_applied"] += 1
                    if record and lag:
                        p = c[C_PROBS]
                        self.commands.append(
                            {
                                "t": t,
                                "vehicle": vid,
                                "s": s,
                                "d": d,
                                "v": v,
                                "accel": accel,
                                "decision": decision or "none",
                                "p_yield_behind": p[0],
                                "p_yield_ahead": p[1],
                                "p_block": p[2],
                                "p_do_nothing": p[3],
                                "merger": self.names.get(c[C_MERGER], ""),
                            }
                        )
            if decision != self.decision.get(vid, ""):
                self.decision[vid] = decision
                self.sim.vehicle.setColor(vid, COLOURS.get(decision, NEUTRAL))
                self.sim.vehicle.setParameter(vid, "mrldm.decision", decision or "none")
            if decision:
                self.counts["decision_" + decision] += 1
            if record:
                self.rows.append(
                    Row(t, vid, "merging" if flags & ipc.MERGING else "main", lane_id, s, d, v, length, decision)
                )
