"""highway-env's merge road as the wire's road (docs/HIGHWAY.md, "The frame").

The merge road of ``merge-v0``: two main lanes along x (lane index 0 at
y = 0, lane 1 at y = 4; y grows to the right), and an access ramp that runs
straight (``j`` to ``k``), converges along a sine (``k`` to ``b``) and ends as
the acceleration lane ``("b", "c", 2)`` beside main lane 1. The frame:

- ``s`` is the position along the target main lane ``("b", "c", 1)``'s
  axis (x on this road), a vehicle's ``s`` its front bumper's;
- ``d`` is the lateral distance from that lane's centre, positive to the
  left (highway-env's lateral coordinate, negated);
- wire lane 0 is main lane 1 (the one the ramp merges into), wire lane 1
  main lane 0, wire lane 100 the ramp: every ramp segment, ending where the
  acceleration lane ends.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mrldm as ipc

# highway-env lane indices (from, to, id) of the merge road.
TARGET_LANE = ("b", "c", 1)
RAMP_END_LANE = ("b", "c", 2)
RAMP_LANES = {("j", "k", 0), ("k", "b", 0), ("b", "c", 2)}
RAMP_LANE_ID = ipc.FIRST_RAMP_LANE_ID


# The main road's segments (from, to); each has main lanes 0 and 1.
MAIN_SEGMENTS = {("a", "b"), ("b", "c"), ("c", "d")}


def main_lane_of(lane_index: tuple[str, str, int]) -> int | None:
    """The main lane (0 or 1) a highway-env lane index lies in, whichever
    segment of the main road it is on; None on the ramp. highway-env
    splits each main lane into three segments: a vehicle on ``("a", "b", 1)``
    and one on ``("b", "c", 1)`` are in the same lane."""
    start, end, k = lane_index
    return k if (start, end) in MAIN_SEGMENTS and k in (0, 1) else None


@dataclass(frozen=True)
class Frame:
    """The frame of one merge road."""

    target: Any  # highway-env's StraightLane ("b", "c", 1)
    origin_s: float
    ramp_end_s: float
    width: float
    # Where the acceleration lane begins beside the target lane.
    ramp_start_s: float = 0.0

    @classmethod
    def of(cls, network: Any) -> Frame:
        """The frame of a road network built as ``merge-v0`` builds it."""
        target = network.get_lane(TARGET_LANE)
        ramp_end = network.get_lane(RAMP_END_LANE)
        origin_s = float(target.start[0])
        start, end = ramp_end.position(0, 0), ramp_end.position(ramp_end.length, 0)
        frame = cls(target, origin_s, 0.0, float(target.width))
        s0, s1 = frame.to_frame(start)[0], frame.to_frame(end)[0]
        return cls(target, origin_s, s1, float(target.width), s0)

    def to_frame(self, position: Any) -> tuple[float, float]:
        """(s, d) of a world position: along the target lane, left positive."""
        longitudinal, lateral = self.target.local_coordinates(position)
        return self.origin_s + float(longitudinal), -float(lateral)

    def wire_lane(self, lane_index: tuple[str, str, int]) -> int | None:
        """The wire lane of a highway-env lane index; None off the merge road."""
        if lane_index in RAMP_LANES:
            return RAMP_LANE_ID
        k = main_lane_of(lane_index)
        return None if k is None else 1 - k

    def header(self) -> ipc.SnapshotHeader:
        """A snapshot header with the road's three lanes."""
        h = ipc.SnapshotHeader(lane_count=3)
        w = self.width
        h.lanes[0] = ipc.Lane(id=0, kind=ipc.LANE_MAIN, merges_into=-1, center_d_m=0.0, width_m=w)
        h.lanes[1] = ipc.Lane(id=1, kind=ipc.LANE_MAIN, merges_into=-1, center_d_m=w, width_m=w)
        h.lanes[2] = ipc.Lane(
            id=RAMP_LANE_ID,
            kind=ipc.LANE_RAMP,
            merges_into=0,
            center_d_m=-w,
            width_m=w,
            start_s_m=self.ramp_start_s,
            end_s_m=self.ramp_end_s,
        )
        return h
