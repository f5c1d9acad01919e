"""A SUMO network seen as mrldm's road: find the on-ramp merge and map SUMO
lanes to the wire frame (docs/SUMO.md, "The frame").

An **acceleration lane** is a lane of an edge that has no outgoing
connection while the lane to its left on the same edge continues: its
vehicles must change lanes to the left to go on. The **auxiliary lane of
a weave** is one too: entered from an on-ramp (no lane that feeds the lane
to its left feeds it), it leads only where the lane to its left does not
go (an off-ramp), so its vehicles change left to stay on the road or
leave by the exit. That edge is the **merge edge**; the lane to the left
of the acceleration lane is the **target main lane**, and the edges it
leads to are where the road goes on (``Merge.continues_to``: a vehicle on
the ramp whose route has none of them is leaving, not merging). The
frame:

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

import mrldm as ipc
import sumolib

# sumolib's network objects (edges, lanes, connections) ship no types.
SumoObject = Any

# Logical lane ids on the wire: the ramp, then the main lanes from the target
# lane leftwards.
RAMP_LANE_ID = ipc.FIRST_RAMP_LANE_ID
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
    # The edges the target main lane leads to: a ramp vehicle whose route
    # has none of them leaves by the weave's exit instead of merging.
    continues_to: set[str] = field(default_factory=set)

    def leaves(self, route: "list[str] | tuple[str, ...]") -> bool:
        """Whether a vehicle with this route (edge ids) leaves the road from
        the ramp lane (by a weave's exit) instead of merging."""
        return not any(edge in self.continues_to for edge in route)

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


def _edges_after(lane: SumoObject) -> set[str]:
    return {c.getToLane().getEdge().getID() for c in lane.getOutgoing()}


def _edges_before(lane: SumoObject) -> set[str]:
    return {src.getEdge().getID() for src in lane.getIncoming() if src.getEdge().getFunction() != "internal"}


def _merges_left(lane: SumoObject, left: SumoObject) -> bool:
    """Whether ``lane``'s vehicles must change to ``left`` to go on: it ends
    (an acceleration lane) or, entered from elsewhere than ``left``, leads
    only where ``left`` does not (the auxiliary lane of a weave)."""
    if not _continues(left) or not lane.getIncoming():
        return False
    if not _continues(lane):
        return True
    return not (_edges_after(lane) & _edges_after(left)) and not (_edges_before(lane) & _edges_before(left))


def acceleration_lanes(net: SumoObject) -> list[tuple[SumoObject, SumoObject]]:
    """(acceleration lane, target main lane) pairs of a network, in edge order:
    acceleration lanes and the auxiliary lanes of weaves."""
    found: list[tuple[SumoObject, SumoObject]] = []
    for edge in net.getEdges(withInternal=False):
        lanes = edge.getLanes()
        if len(lanes) < 2 or not any(_continues(lane) for lane in lanes):
            continue
        for i, lane in enumerate(lanes[:-1]):
            if _merges_left(lane, lanes[i + 1]):
                found.append((lane, lanes[i + 1]))
    return found


def junction_merges(net: SumoObject) -> list[tuple[SumoObject, SumoObject]]:
    """(ramp lane, target main lane) pairs where a ramp joins the main road
    at a junction with no acceleration lane: a lane fed by the lanes of two
    edges, the ramp being the one of lower priority (fewer lanes when the
    priorities are equal). A lane fed by three edges, or by two alike, is
    left out (an intersection, not a ramp)."""
    found: list[tuple[SumoObject, SumoObject]] = []
    for edge in net.getEdges(withInternal=False):
        for lane in edge.getLanes():
            feeders: dict[str, SumoObject] = {}
            for src in lane.getIncoming():
                if src.getEdge().getFunction() != "internal":
                    feeders.setdefault(src.getEdge().getID(), src)
            if len(feeders) != 2:
                continue
            rank = sorted(feeders.values(), key=lambda s: (s.getEdge().getPriority(), s.getEdge().getLaneNumber()))
            low, high = (r.getEdge() for r in rank)
            if (low.getPriority(), low.getLaneNumber()) == (high.getPriority(), high.getLaneNumber()):
                continue
            found.append((rank[0], lane))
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

    The merge is the network's acceleration lane or weave, or, when it has
    neither, its ramp that joins at a junction. With several,
    ``ramp_lane`` (a SUMO lane id) picks one; ``main_lane`` overrides the
    target main lane (by default the lane to the left of the ramp lane, or
    the lane it joins at the junction)."""
    net = sumolib.net.readNet(net_file, withInternal=True)
    candidates = acceleration_lanes(net)
    if not candidates:
        candidates = junction_merges(net)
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
                f"{net_file}: no acceleration lane (a lane without outgoing connections beside one that continues), "
                "no weave (an auxiliary lane from an on-ramp to an exit) and no ramp joining at a junction; "
                "give --ramp-lane and --main-lane"
            )
        if len(candidates) > 1:
            names = ", ".join(r.getID() for r, _ in candidates)
            raise NetworkError(f"{net_file}: several merges (ramp lanes {names}); pick one with --ramp-lane")
        ramp, left = candidates[0]
    if main_lane is not None:
        try:
            left = net.getLane(main_lane)
        except KeyError:
            raise NetworkError(f"--main-lane {main_lane}: no such lane in {net_file}") from None
        if left.getEdge() != ramp.getEdge() and left not in [c.getToLane() for c in ramp.getOutgoing()]:
            raise NetworkError(
                f"--main-lane {main_lane} is neither on the ramp lane's edge {ramp.getEdge().getID()} "
                "nor a lane the ramp lane leads into at a junction"
            )
    assert left is not None, "either found beside the ramp lane or given as --main-lane"
    if left.getEdge() != ramp.getEdge():
        merge, up, down = _junction_frame(net, ramp, left)
    else:
        merge, up, down = _lane_frame(ramp, left)
    _map_along(merge, net, up, down, upstream_m, downstream_m)
    node = net.getEdge(merge.edge).getFromNode()
    merge.junction = node.getID()
    merge.junction_xy = node.getCoord()
    return merge


Lanes = list[SumoObject]


def _main_lanes(edge: SumoObject, t: int) -> tuple[list[LogicalLane], dict[int, int]]:
    """The logical main lanes: ``edge``'s lanes from index ``t`` (the target
    lane) leftwards, and the index of each in the list."""
    lanes_e = edge.getLanes()
    logical: list[LogicalLane] = []
    center = 0.0
    by_index: dict[int, int] = {}
    for k, lane in enumerate(lanes_e[t:]):
        if k > 0:
            center += 0.5 * (lanes_e[t + k - 1].getWidth() + lane.getWidth())
        by_index[t + k] = len(logical)
        logical.append(LogicalLane(MAIN_LANE_ID0 + k, "main", center, lane.getWidth()))
    if len(logical) + 1 > ipc.MAX_LANES:
        raise NetworkError(
            f"{edge.getID()}: {len(logical)} main lanes; the wire carries at most {ipc.MAX_LANES} lanes in all"
        )
    return logical, by_index


def _lane_frame(ramp: SumoObject, left: SumoObject) -> tuple[Merge, Lanes, Lanes]:
    """The frame of a ramp lane beside its target lane on one edge (an
    acceleration lane, a weave's auxiliary lane), with the lanes to map
    upstream and downstream from."""
    edge = ramp.getEdge()
    lanes_e = edge.getLanes()
    a, t = ramp.getIndex(), left.getIndex()
    if t <= a:
        raise NetworkError("the target main lane must be to the left of the ramp lane (right-hand traffic)")
    logical, by_index = _main_lanes(edge, t)
    ramp_center = -sum(lanes_e[i].getWidth() for i in range(a + 1, t)) - 0.5 * (
        lanes_e[a].getWidth() + lanes_e[t].getWidth()
    )
    by_index[a] = len(logical)
    logical.append(LogicalLane(RAMP_LANE_ID, "ramp", ramp_center, ramp.getWidth(), ramp.getLength(), MAIN_LANE_ID0))
    merge = Merge(edge.getID(), ramp.getID(), left.getID(), ramp.getLength(), logical)
    merge.continues_to = _edges_after(left)
    for idx, k in by_index.items():
        merge.lane_map[lanes_e[idx].getID()] = (k, 0.0)
    mapped = [lanes_e[i] for i in by_index]
    return merge, mapped, [lane for lane in mapped if lane != ramp]


def _junction_frame(net: SumoObject, ramp: SumoObject, target: SumoObject) -> tuple[Merge, Lanes, Lanes]:
    """The frame of a ramp that joins ``target`` at a junction (no
    acceleration lane): ``s`` is 0 where the target lane's edge starts, the
    ramp (its lane and the junction lane it drives through) ends there
    (``end_s`` 0), beside the target lane to its right."""
    edge = target.getEdge()
    logical, by_index = _main_lanes(edge, target.getIndex())
    ramp_center = -0.5 * (ramp.getWidth() + target.getWidth())
    ramp_index = len(logical)
    logical.append(LogicalLane(RAMP_LANE_ID, "ramp", ramp_center, ramp.getWidth(), 0.0, MAIN_LANE_ID0))
    merge = Merge(edge.getID(), ramp.getID(), target.getID(), 0.0, logical)
    merge.continues_to = _edges_after(target)
    lanes_e = edge.getLanes()
    for idx, k in by_index.items():
        merge.lane_map[lanes_e[idx].getID()] = (k, 0.0)
    conns = [c for c in ramp.getOutgoing() if c.getToLane() == target]
    start = 0.0
    for v in reversed(_via_chain(conns[0], net) if conns else []):
        start -= v.getLength()
        merge.lane_map[v.getID()] = (ramp_index, start)
    merge.lane_map[ramp.getID()] = (ramp_index, start - ramp.getLength())
    mapped = [lanes_e[i] for i in by_index]
    return merge, [*mapped, ramp], mapped


def _map_along(merge: Merge, net: SumoObject, up: Lanes, down: Lanes, upstream_m: float, downstream_m: float) -> None:
    """Maps the lanes that lead into ``up`` (within ``upstream_m`` of the
    frame's origin) and those ``down`` leads into (to ``downstream_m`` past
    the ramp's end) onto the logical lane they lead into or come from."""
    frontier = list(up)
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

    frontier = list(down)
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
