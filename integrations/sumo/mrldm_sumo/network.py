"""A SUMO network seen as mrldm's road: find the on-ramp merge and map SUMO
lanes to the wire frame (docs/SUMO.md, "The frame").

An **acceleration lane** is a lane of an edge that has no outgoing
connection while the lane to its left on the same edge continues: its
vehicles must change lanes to the left to go on. That edge is the **merge
edge**; the lane to the left of the acceleration lane is the **target main
lane**. The frame:

- ``s`` runs along the road, 0 at the start of the merge edge, through
  consecutive edges and junction lanes upstream (negative) and downstream;
  a SUMO lane position (the vehicle's front) becomes ``offset(lane) + pos``.
- ``d`` is 0 at the centre of the target main lane and grows to the left;
  a lane's centre is the sum of the lane widths between, and a vehicle's
  ``d`` is its lane's centre plus SUMO's lateral offset within the lane.
- Every SUMO lane on the chain maps to one **logical lane**: the ramp (the
  acceleration lane and every lane that leads only into it) or one of the
  main lanes of the merge edge (upstream and downstream lanes by the
  connections that lead into or out of them).
- The ramp ends where the acceleration lane ends: ``end_s`` is its length.
"""

from dataclasses import dataclass, field
from typing import Any

import sumolib

# sumolib's network objects (edges, lanes, connections) ship no types.
SumoObject = Any

# Logical lane ids on the wire: the ramp, then the main lanes from the target
# lane leftwards.
RAMP_LANE_ID = 100
MAIN_LANE_ID0 = 0


class NetworkError(Exception):
    """The network has no usable merge, or an ambiguous one."""


@dataclass
class LogicalLane:
    """One lane of the wire road."""

    id: int
    kind: str  # "main" or "ramp"
    center_d: float
    width: float
    end_s: float = 0.0
    merges_into: int = -1


@dataclass
class Merge:
    """An on-ramp merge and the frame around it."""

    edge: str
    ramp_lane: str
    main_lane: str
    end_s: float
    lanes: list[LogicalLane]
    # SUMO lane id -> (logical lane index into ``lanes``, s offset of the lane start)
    lane_map: dict[str, tuple[int, float]] = field(default_factory=dict)
    # The junction at the start of the merge edge, and its position.
    junction: str = ""
    junction_xy: tuple[float, float] = (0.0, 0.0)

    def logical(self, lane_id: str) -> LogicalLane | None:
        """The logical lane of a SUMO lane, or None off the chain."""
        m = self.lane_map.get(lane_id)
        return None if m is None else self.lanes[m[0]]

    def to_frame(self, lane_id: str, lane_pos: float, lat_pos: float) -> tuple[LogicalLane, float, float] | None:
        """(logical lane, s, d) of a vehicle, or None off the chain."""
        m = self.lane_map.get(lane_id)
        if m is None:
            return None
        lane = self.lanes[m[0]]
        return lane, m[1] + lane_pos, lane.center_d + lat_pos


def _continues(lane: SumoObject) -> bool:
    return len(lane.getOutgoing()) > 0


def acceleration_lanes(net: SumoObject) -> list[tuple[SumoObject, SumoObject]]:
    """(acceleration lane, target main lane) pairs of a network, in edge order."""
    found: list[tuple[SumoObject, SumoObject]] = []
    for edge in net.getEdges(withInternal=False):
        lanes = edge.getLanes()
        if len(lanes) < 2 or not any(_continues(lane) for lane in lanes):
            continue
        for i, lane in enumerate(lanes[:-1]):
            left = lanes[i + 1]
            if not _continues(lane) and _continues(left) and lane.getIncoming():
                found.append((lane, left))
    return found


def _via_chain(conn: SumoObject, net: SumoObject) -> list[SumoObject]:
    """The internal lanes a connection drives through, in order."""
    out = []
    via = conn.getViaLaneID()
    while via:
        lane = net.getLane(via)
        out.append(lane)
        nxt = [c for c in lane.getOutgoing()]
        via = nxt[0].getViaLaneID() if nxt and nxt[0].getViaLaneID() else ""
    return out


def find_merge(
    net_file: str,
    ramp_lane: str | None = None,
    main_lane: str | None = None,
    upstream_m: float = 400.0,
    downstream_m: float = 200.0,
) -> Merge:
    """Reads ``net_file`` and builds the frame around its merge.

    With several acceleration lanes, ``ramp_lane`` (a SUMO lane id) picks
    one; ``main_lane`` overrides the target main lane (by default the lane
    to the left of the ramp lane)."""
    net = sumolib.net.readNet(net_file, withInternal=True)
    candidates = acceleration_lanes(net)
    if ramp_lane is not None:
        try:
            ramp = net.getLane(ramp_lane)
        except KeyError:
            raise NetworkError(f"--ramp-lane {ramp_lane}: no such lane in {net_file}") from None
        left = {r.getID(): m for r, m in candidates}.get(ramp_lane)
        if main_lane is None and left is None:
            raise NetworkError(f"--ramp-lane {ramp_lane} does not end beside a continuing lane; give --main-lane")
    else:
        if not candidates:
            raise NetworkError(
                f"{net_file}: no acceleration lane (a lane without outgoing connections beside one that continues); "
                "give --ramp-lane and --main-lane"
            )
        if len(candidates) > 1:
            names = ", ".join(r.getID() for r, _ in candidates)
            raise NetworkError(f"{net_file}: several acceleration lanes ({names}); pick one with --ramp-lane")
        ramp, left = candidates[0]
    if main_lane is not None:
        try:
            left = net.getLane(main_lane)
        except KeyError:
            raise NetworkError(f"--main-lane {main_lane}: no such lane in {net_file}") from None
        if left.getEdge() != ramp.getEdge():
            raise NetworkError(f"--main-lane {main_lane} is not on the ramp lane's edge {ramp.getEdge().getID()}")
    assert left is not None, "either found beside the ramp lane or given as --main-lane"
    edge = ramp.getEdge()
    lanes_e = edge.getLanes()
    a, t = ramp.getIndex(), left.getIndex()
    if t <= a:
        raise NetworkError("the target main lane must be to the left of the ramp lane (right-hand traffic)")

    # Logical lanes: the ramp, then the merge edge's lanes from the target lane leftwards.
    logical: list[LogicalLane] = []
    center = 0.0
    by_index: dict[int, int] = {}
    for k, lane in enumerate(lanes_e[t:]):
        if k > 0:
            center += 0.5 * (lanes_e[t + k - 1].getWidth() + lane.getWidth())
        by_index[t + k] = len(logical)
        logical.append(LogicalLane(MAIN_LANE_ID0 + k, "main", center, lane.getWidth()))
    ramp_center = -sum(lanes_e[i].getWidth() for i in range(a + 1, t)) - 0.5 * (
        lanes_e[a].getWidth() + lanes_e[t].getWidth()
    )
    ramp_index = len(logical)
    logical.append(LogicalLane(RAMP_LANE_ID, "ramp", ramp_center, ramp.getWidth(), ramp.getLength(), MAIN_LANE_ID0))
    by_index[a] = ramp_index
    if len(logical) > 8:
        raise NetworkError(f"{edge.getID()}: {len(logical) - 1} main lanes; the wire carries at most 8 lanes in all")

    merge = Merge(edge.getID(), ramp.getID(), left.getID(), ramp.getLength(), logical)
    for idx, k in by_index.items():
        merge.lane_map[lanes_e[idx].getID()] = (k, 0.0)

    # Upstream: lanes that lead into a mapped lane take its logical lane.
    frontier = [lanes_e[i] for i in by_index]
    while frontier:
        nxt = []
        for lane in frontier:
            k, off = merge.lane_map[lane.getID()]
            for src in lane.getIncoming():
                if src.getEdge().getFunction() == "internal" or src.getID() in merge.lane_map:
                    continue
                conns = [c for c in src.getOutgoing() if c.getToLane() == lane]
                via = _via_chain(conns[0], net) if conns else []
                start = off
                for v in reversed(via):
                    start -= v.getLength()
                    merge.lane_map[v.getID()] = (k, start)
                start -= src.getLength()
                merge.lane_map[src.getID()] = (k, start)
                if start + src.getLength() > -upstream_m:
                    nxt.append(src)
        frontier = nxt

    # Downstream: lanes a mapped lane leads into take its logical lane.
    frontier = [lanes_e[i] for i in by_index if i != a]
    while frontier:
        nxt = []
        for lane in frontier:
            k, off = merge.lane_map[lane.getID()]
            for c in lane.getOutgoing():
                dst = c.getToLane()
                if dst.getID() in merge.lane_map:
                    continue
                start = off + lane.getLength()
                for v in _via_chain(c, net):
                    merge.lane_map[v.getID()] = (k, start)
                    start += v.getLength()
                merge.lane_map[dst.getID()] = (k, start)
                if start < merge.end_s + downstream_m:
                    nxt.append(dst)
        frontier = nxt

    node = edge.getFromNode()
    merge.junction = node.getID()
    merge.junction_xy = node.getCoord()
    return merge
