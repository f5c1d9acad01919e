"""A SUMO network seen as mrldm's road: find every on-ramp merge of a
network and map SUMO lanes to the wire frame (docs/SUMO.md, "The frame").

A merge is found without lane flags, as one of:

- an **acceleration lane**: a lane of an edge that has no outgoing
  connection while its neighbour towards the road's centre continues, and
  that is not fed from where that neighbour is (a lane the main road feeds
  and that ends is a lane drop, not a ramp); on the right of the road
  (the rightmost lane, merging left) or on the left (the leftmost,
  merging right);
- the **auxiliary lane of a weave**: entered from an on-ramp (no lane that
  feeds its neighbour feeds it), it leads only where its neighbour does
  not go (an off-ramp), so its vehicles change lanes to stay on the road or
  leave by the exit (wire lane kind 2, auxiliary);
- a **junction merge**: a lane fed by the lanes of two edges, the ramp
  being the one of lower priority (fewer lanes when the priorities are
  equal): a ramp that joins with no acceleration lane.

The merges that follow one another along a main road share one **frame**
(a corridor):

- ``s`` runs along the main road, 0 at the start of the first merge's edge,
  through consecutive edges and junction lanes upstream (negative) and
  downstream, following at each junction the edge most of the main lanes
  continue to (an exit is left); a SUMO lane position (the vehicle's
  front) becomes ``offset(lane) + pos``. A second corridor (the other
  direction of a freeway, another road) gets its own ``s``, 1,000 km on.
- ``d`` is 0 at the centre of the corridor's rightmost main lane and grows
  to the left; a lane's centre is the sum of the lane widths between, and
  a vehicle's ``d`` is its lane's centre plus SUMO's lateral offset.
- Every SUMO lane on the chain maps to one **logical lane**: a main lane
  (ids 0, 1, ... from the right; 10, 11, ... in a second corridor), or a
  ramp (ids 100, 101, ... along the road; the acceleration lane and every
  lane that leads only into it).
- A ramp lies beside its main lane from the start of its edge to the end of
  its acceleration lane; a junction merge's ramp starts and ends where the
  lane it joins begins.
"""

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import mrldm as ipc
import sumolib

# sumolib's network objects (edges, lanes, connections) ship no types.
SumoObject = Any

# Logical lane ids on the wire: ramps from 100 along the road, main lanes
# from 0 (the rightmost), a further corridor's main lanes from 10 k.
RAMP_LANE_ID = ipc.FIRST_RAMP_LANE_ID
MAIN_LANE_ID0 = 0


class NetworkError(Exception):
    """The network has no usable merge, or a flag names a lane that is none."""


# Corridors after the first lie this far on along ``s``, m, so that no
# vehicle of one is ever near a vehicle of another on the wire.
CORRIDOR_SPACING_M = 1e6
# The most corridors (main-lane ids 10 k + i).
MAX_CORRIDORS = 10


@dataclass
class LogicalLane:
    """One lane of the wire road."""

    id: int
    kind: str  # "main", "ramp" or "auxiliary"
    center_d: float
    width: float
    end_s: float = 0.0
    merges_into: int = -1
    start_s: float = 0.0


@dataclass
class Ramp:
    """One merge of the road: its ramp lane and the main lane it joins."""

    #: The wire id of its logical lane.
    lane_id: int
    #: "ramp" (an acceleration lane), "auxiliary" (a weave) or "junction".
    kind: str
    #: "right" or "left" of its main lane.
    side: str
    #: The edge the merge happens on (for a junction merge, the edge the
    #: ramp joins).
    edge: str
    ramp_lane: str
    main_lane: str
    #: The wire id of the main lane it merges into.
    target: int
    start_s: float
    end_s: float
    #: The junction at the start of ``edge``, and its position.
    junction: str = ""
    junction_xy: tuple[float, float] = (0.0, 0.0)
    #: The edges the target main lane leads to: a vehicle on the ramp whose
    #: route has none of them leaves by the weave's exit instead of merging.
    continues_to: set[str] = field(default_factory=set)

    def leaves(self, route: "list[str] | tuple[str, ...]") -> bool:
        """Whether a vehicle with this route (edge ids) leaves the road from
        the ramp lane (by a weave's exit) instead of merging."""
        return not any(edge in self.continues_to for edge in route)


@dataclass
class Road:
    """Every merge of a network and the frame around them."""

    lanes: list[LogicalLane]
    ramps: list[Ramp]
    # SUMO lane id -> (logical lane index into ``lanes``, s offset of the lane start)
    lane_map: dict[str, tuple[int, float]] = field(default_factory=dict)
    # Per logical lane index: the zone (s from, s to) a vehicle on it is sent in.
    zone: dict[int, tuple[float, float]] = field(default_factory=dict)

    def logical(self, lane_id: str) -> LogicalLane | None:
        """The logical lane of a SUMO lane, or None off the road."""
        m = self.lane_map.get(lane_id)
        return None if m is None else self.lanes[m[0]]

    def to_frame(self, lane_id: str, lane_pos: float, lat_pos: float) -> tuple[LogicalLane, float, float] | None:
        """(logical lane, s, d) of a vehicle, or None off the road."""
        m = self.lane_map.get(lane_id)
        if m is None:
            return None
        lane = self.lanes[m[0]]
        return lane, m[1] + lane_pos, lane.center_d + lat_pos

    def ramp(self, lane_id: int) -> Ramp | None:
        """The ramp whose logical lane is ``lane_id``."""
        return next((r for r in self.ramps if r.lane_id == lane_id), None)

    def targets(self) -> dict[int, int]:
        """Each ramp's wire id -> the wire id of the main lane it joins."""
        return {r.lane_id: r.target for r in self.ramps}


def _continues(lane: SumoObject) -> bool:
    return len(lane.getOutgoing()) > 0


def _edges_after(lane: SumoObject) -> set[str]:
    return {c.getToLane().getEdge().getID() for c in lane.getOutgoing()}


def _edges_before(lane: SumoObject) -> set[str]:
    return {src.getEdge().getID() for src in lane.getIncoming() if src.getEdge().getFunction() != "internal"}


def _merges_into(lane: SumoObject, neighbour: SumoObject) -> bool:
    """Whether ``lane``'s vehicles must change to ``neighbour`` to go on:
    entered from elsewhere than ``neighbour``, it ends (an acceleration
    lane) or leads only where ``neighbour`` does not (a weave's auxiliary
    lane)."""
    if not _continues(neighbour) or not lane.getIncoming():
        return False
    if _edges_before(lane) & _edges_before(neighbour):
        return False
    return not _continues(lane) or not (_edges_after(lane) & _edges_after(neighbour))


@dataclass
class _Candidate:
    ramp: SumoObject  # the ramp's SUMO lane
    target: SumoObject  # the main lane it joins
    kind: str
    side: str


def acceleration_lanes(net: SumoObject) -> list[tuple[SumoObject, SumoObject]]:
    """(acceleration lane, target main lane) pairs of a network, in edge
    order: acceleration lanes and the auxiliary lanes of weaves, on the
    right of the road (the rightmost lane) or on its left (the leftmost)."""
    return [(c.ramp, c.target) for c in _lane_candidates(net)]


def _lane_candidates(net: SumoObject) -> list[_Candidate]:
    found: list[_Candidate] = []
    for edge in net.getEdges(withInternal=False):
        lanes = edge.getLanes()
        if len(lanes) < 2:
            continue
        for lane, neighbour, side in ((lanes[0], lanes[1], "right"), (lanes[-1], lanes[-2], "left")):
            if _merges_into(lane, neighbour):
                kind = "auxiliary" if _continues(lane) else "ramp"
                found.append(_Candidate(lane, neighbour, kind, side))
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


def _candidates(net: SumoObject, net_file: str, ramp_lanes: Iterable[str] | None) -> list[_Candidate]:
    """Every merge of the network, or those of ``ramp_lanes`` (refused by
    name when a lane is not the ramp lane of a merge)."""
    found = _lane_candidates(net)
    for ramp, target in junction_merges(net):
        side = (
            "left" if target.getIndex() == target.getEdge().getLaneNumber() - 1 and target.getIndex() > 0 else "right"
        )
        found.append(_Candidate(ramp, target, "junction", side))
    if ramp_lanes is None:
        if not found:
            raise NetworkError(
                f"{net_file}: no acceleration lane (a lane without outgoing connections beside one that continues), "
                "no weave (an auxiliary lane from an on-ramp to an exit) and no ramp joining at a junction"
            )
        return found
    by_lane = {c.ramp.getID(): c for c in found}
    chosen = []
    for name in ramp_lanes:
        try:
            net.getLane(name)
        except (KeyError, ValueError):
            raise NetworkError(f"--ramp-lane {name}: no such lane in {net_file}") from None
        if name not in by_lane:
            known = ", ".join(sorted(by_lane)) or "none"
            raise NetworkError(f"--ramp-lane {name} is not the ramp lane of a merge (the network's: {known})")
        chosen.append(by_lane[name])
    return chosen


def find_road(
    net_file: str,
    ramp_lanes: Iterable[str] | None = None,
    upstream_m: float = 400.0,
    downstream_m: float = 200.0,
    main_lane: str | None = None,
) -> Road:
    """Reads ``net_file`` and builds the frame around every merge it has:
    acceleration lanes and weaves on either side, and ramps that join at a
    junction. ``ramp_lanes`` (SUMO lane ids) restricts it to those merges;
    ``main_lane``, with a single ramp lane, pairs that lane with this main
    lane whether or not it was detected. Merges along one main road share a
    corridor; merges on other roads get corridors of their own."""
    net = sumolib.net.readNet(net_file, withInternal=True)
    chosen = list(ramp_lanes) if ramp_lanes is not None else None
    if main_lane is not None:
        if chosen is None or len(chosen) != 1:
            raise NetworkError("--main-lane pairs one --ramp-lane: give exactly one")
        pending = [_given(net, net_file, chosen[0], main_lane)]
    else:
        pending = _candidates(net, net_file, chosen)
    road = Road([], [])
    corridor = 0
    while pending:
        if corridor >= MAX_CORRIDORS:
            raise NetworkError(f"{net_file}: merges on more than {MAX_CORRIDORS} separate roads")
        first = _most_upstream(pending, net)
        if first.target.getID() in road.lane_map:
            raise NetworkError(
                f"ramp lane {first.ramp.getID()}: its main lane {first.target.getID()} lies on two roads"
            )
        taken = _corridor(road, net, first, pending, corridor, upstream_m, downstream_m)
        if first not in taken:
            raise NetworkError(
                f"ramp lane {first.ramp.getID()}: its main lane {first.target.getID()} is not a main lane"
            )
        pending = [c for c in pending if c not in taken]
        corridor += 1
    if len(road.lanes) > ipc.MAX_LANES:
        raise NetworkError(
            f"{net_file}: {len(road.lanes)} lanes ({len(road.ramps)} ramps), "
            f"more than the {ipc.MAX_LANES} the wire carries; pick some with --ramp-lane"
        )
    return road


def _given(net: SumoObject, net_file: str, ramp_lane: str, main_lane: str) -> _Candidate:
    """The merge of ``ramp_lane`` into ``main_lane``, as a user pairs them."""
    lanes = []
    for flag, name in (("--ramp-lane", ramp_lane), ("--main-lane", main_lane)):
        try:
            lanes.append(net.getLane(name))
        except (KeyError, ValueError):
            raise NetworkError(f"{flag} {name}: no such lane in {net_file}") from None
    ramp, main = lanes
    if main.getEdge() == ramp.getEdge():
        side = "right" if ramp.getIndex() < main.getIndex() else "left"
        return _Candidate(ramp, main, "auxiliary" if _continues(ramp) else "ramp", side)
    if main in [c.getToLane() for c in ramp.getOutgoing()]:
        return _Candidate(ramp, main, "junction", "right")
    raise NetworkError(
        f"--main-lane {main_lane} is neither on the ramp lane's edge {ramp.getEdge().getID()} "
        "nor a lane the ramp lane leads into at a junction"
    )


def _next_edge(edge: SumoObject, lanes: list[SumoObject]) -> SumoObject | None:
    """The edge the main road goes on to after ``edge``: the one most of
    ``lanes`` (its main lanes) lead to, the leftmost lane's on a tie."""
    votes: dict[str, int] = {}
    by_id: dict[str, SumoObject] = {}
    for k, lane in enumerate(lanes):
        for c in lane.getOutgoing():
            e = c.getToLane().getEdge()
            # The leftmost lane's edge wins a tie by a fraction of a vote.
            votes[e.getID()] = votes.get(e.getID(), 0) + 1000 + k
            by_id[e.getID()] = e
    if not votes:
        return None
    return by_id[max(votes, key=lambda e: votes[e])]


def _reaches(a: SumoObject, b: SumoObject, limit: int = 200) -> bool:
    """Whether edge ``b`` lies downstream of edge ``a`` along the main road."""
    edge, seen = a, set()
    for _ in range(limit):
        lanes = [lane for lane in edge.getLanes() if _continues(lane)]
        nxt = _next_edge(edge, lanes)
        if nxt is None or nxt.getID() in seen:
            return False
        if nxt == b:
            return True
        seen.add(nxt.getID())
        edge = nxt
    return False


def _most_upstream(cands: list[_Candidate], net: SumoObject) -> _Candidate:
    """A merge no other of ``cands`` lies upstream of."""
    for c in cands:
        e = c.target.getEdge()
        if not any(o.target.getEdge() != e and _reaches(o.target.getEdge(), e) for o in cands):
            return c
    return cands[0]


def _main_lanes_of(edge: SumoObject, ramp_lanes: set[str]) -> list[SumoObject]:
    """An edge's main lanes: every lane but the ramps' own."""
    return [lane for lane in edge.getLanes() if lane.getID() not in ramp_lanes]


def _corridor(
    road: Road,
    net: SumoObject,
    first: _Candidate,
    pending: list[_Candidate],
    k: int,
    upstream_m: float,
    downstream_m: float,
) -> list[_Candidate]:
    """Adds corridor ``k`` (the main road through ``first``) to ``road``:
    its main lanes, the ramps of ``pending`` along it, their lane maps.
    Returns the merges it took."""
    base_s = k * CORRIDOR_SPACING_M
    ramp_ids = {c.ramp.getID() for c in pending}
    edge = first.target.getEdge()
    mains = _main_lanes_of(edge, ramp_ids)
    main_index0 = len(road.lanes)
    centre = 0.0
    for i, lane in enumerate(mains):
        if i > 0:
            centre += 0.5 * (mains[i - 1].getWidth() + lane.getWidth())
        road.lanes.append(LogicalLane(10 * k + i, "main", centre, lane.getWidth()))
        road.lane_map[lane.getID()] = (main_index0 + i, base_s)
    on_this_road = [c for c in pending if _on_road(c, first, net)]
    taken: list[_Candidate] = []
    mapped_main: list[SumoObject] = list(mains)
    s_edge = base_s
    seen = {edge.getID()}
    last_end = base_s
    # Walk the main road downstream, edge by edge, taking the merges on it.
    while True:
        for c in pending:
            if c in taken or c.target.getEdge() != edge or c.target.getID() not in road.lane_map:
                continue
            _add_ramp(road, net, c, upstream_m)
            taken.append(c)
            last_end = max(last_end, road.ramps[-1].end_s)
        if s_edge > last_end + downstream_m and all(c in taken for c in on_this_road):
            break
        nxt = _next_edge(edge, mapped_main)
        if nxt is None or nxt.getID() in seen:
            break
        seen.add(nxt.getID())
        newly: list[SumoObject] = []
        for lane in mapped_main:
            idx, off = road.lane_map[lane.getID()]
            for conn in lane.getOutgoing():
                dst = conn.getToLane()
                if dst.getEdge() != nxt or dst.getID() in road.lane_map or dst.getID() in ramp_ids:
                    continue
                start = off + lane.getLength()
                for v in _via_chain(conn, net):
                    road.lane_map.setdefault(v.getID(), (idx, start))
                    start += v.getLength()
                road.lane_map[dst.getID()] = (idx, start)
                newly.append(dst)
        if not newly:
            break
        s_edge = min(road.lane_map[lane.getID()][1] for lane in newly)
        edge, mapped_main = nxt, newly
    _map_upstream(road, net, mains, base_s - upstream_m)
    # Every lane of the corridor is sent from upstream_m before its start
    # to downstream_m after its last ramp.
    lo, hi = base_s - upstream_m, last_end + downstream_m
    for idx in range(main_index0, len(road.lanes)):
        road.zone[idx] = (lo, hi)
    for name in [n for n, (idx, off) in road.lane_map.items() if idx >= main_index0 and off > hi]:
        del road.lane_map[name]
    return taken


def _on_road(c: _Candidate, first: _Candidate, net: SumoObject) -> bool:
    """Whether merge ``c`` lies on the main road through ``first``."""
    a, b = first.target.getEdge(), c.target.getEdge()
    return a == b or _reaches(a, b)


def _add_ramp(road: Road, net: SumoObject, c: _Candidate, upstream_m: float) -> None:
    """Adds merge ``c``, whose target lane is mapped already."""
    t_idx, t_off = road.lane_map[c.target.getID()]
    target = road.lanes[t_idx]
    lane_id = RAMP_LANE_ID + len(road.ramps)
    edge = c.target.getEdge()
    sign = -1.0 if c.side == "right" else 1.0
    if c.kind == "junction":
        centre = target.center_d + sign * 0.5 * (c.ramp.getWidth() + c.target.getWidth())
        start = end = t_off
    else:
        lanes_e = edge.getLanes()
        a, t = c.ramp.getIndex(), c.target.getIndex()
        between = sum(lanes_e[i].getWidth() for i in range(min(a, t) + 1, max(a, t)))
        centre = target.center_d + sign * (between + 0.5 * (c.ramp.getWidth() + c.target.getWidth()))
        start, end = t_off, t_off + c.ramp.getLength()
    kind = "auxiliary" if c.kind == "auxiliary" else "ramp"
    road.lanes.append(LogicalLane(lane_id, kind, centre, c.ramp.getWidth(), end, target.id, start))
    idx = len(road.lanes) - 1
    node = edge.getFromNode()
    road.ramps.append(
        Ramp(
            lane_id,
            c.kind,
            c.side,
            edge.getID(),
            c.ramp.getID(),
            c.target.getID(),
            target.id,
            start,
            end,
            node.getID(),
            node.getCoord(),
            # A ramp that joins at a junction joins the target's own edge.
            _edges_after(c.target) | ({edge.getID()} if c.kind == "junction" else set()),
        )
    )
    if c.kind == "junction":
        conns = [x for x in c.ramp.getOutgoing() if x.getToLane() == c.target]
        at = end
        for v in reversed(_via_chain(conns[0], net) if conns else []):
            at -= v.getLength()
            road.lane_map[v.getID()] = (idx, at)
        road.lane_map[c.ramp.getID()] = (idx, at - c.ramp.getLength())
    else:
        road.lane_map[c.ramp.getID()] = (idx, start)
    # The ramp's own road upstream, to upstream_m before its start.
    _map_upstream(road, net, [c.ramp], start - upstream_m)


def _map_upstream(road: Road, net: SumoObject, lanes: list[SumoObject], until_s: float) -> None:
    """Maps the lanes that lead into ``lanes`` (mapped already), back to
    ``until_s``, onto the logical lane they lead into."""
    frontier = list(lanes)
    while frontier:
        nxt = []
        for lane in frontier:
            k, off = road.lane_map[lane.getID()]
            for src in lane.getIncoming():
                if src.getEdge().getFunction() == "internal" or src.getID() in road.lane_map:
                    continue
                conns = [c for c in src.getOutgoing() if c.getToLane() == lane]
                start = off
                for v in reversed(_via_chain(conns[0], net) if conns else []):
                    start -= v.getLength()
                    road.lane_map[v.getID()] = (k, start)
                start -= src.getLength()
                road.lane_map[src.getID()] = (k, start)
                if start + src.getLength() > until_s:
                    nxt.append(src)
        frontier = nxt
