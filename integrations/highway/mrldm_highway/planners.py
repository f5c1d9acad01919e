"""Ego merge planners for ``mrldm-merge-v0`` (docs/HIGHWAY.md, "The planner
benchmark").

- ``idm``: highway-env's own IDM/MOBIL vehicle (``ego="idm"``);
- ``gap``: :class:`GapAcceptanceVehicle`, a rule-based gap-acceptance
  merger written here;
- ``policy``: a stable-baselines3 policy driving highway-env's
  ``DiscreteMetaAction`` (``ego="agent"``), trained by
  ``python -m mrldm_highway train-policy``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from highway_env.vehicle.behavior import IDMVehicle

from .frame import RAMP_LANES, main_lane_of

# The acceleration lane and the main lane it merges into (merge-v0's road).
ACCELERATION_LANE = ("b", "c", 2)
TARGET_LANE = ("b", "c", 1)

# Target speeds of the ``policy`` ego's DiscreteMetaAction, m/s. merge-v0's
# default (20, 25, 30) cannot stop before the end of the acceleration lane.
POLICY_TARGET_SPEEDS = [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0]


@dataclass(frozen=True)
class GapRule:
    """When :class:`GapAcceptanceVehicle` takes a gap: the gap to the vehicle
    that will be ahead is at least ``lead_min_m + lead_headway_s * v``; the
    gap to the vehicle that will be behind (the lag) at least ``lag_min_m +
    lag_headway_s * v_lag + closing_horizon_s * max(0, v_lag - v)``. Gaps
    are bumper to bumper, along the target lane."""

    lead_min_m: float = 4.0
    lead_headway_s: float = 0.8
    lag_min_m: float = 4.0
    lag_headway_s: float = 0.8
    closing_horizon_s: float = 2.0

    def accepts(self, v: float, lead: tuple[float, float] | None, lag: tuple[float, float] | None) -> bool:
        """``lead``, ``lag``: (gap m, speed m/s) of the vehicles ahead and
        behind in the target lane, ``None`` when there is none."""
        if lead is not None and lead[0] < self.lead_min_m + self.lead_headway_s * v:
            return False
        if lag is not None:
            gap, v_lag = lag
            if gap < self.lag_min_m + self.lag_headway_s * v_lag + self.closing_horizon_s * max(0.0, v_lag - v):
                return False
        return True


class GapAcceptanceVehicle(IDMVehicle):  # type: ignore[misc]
    """A rule-based merger: IDM along its lane (it stops behind the end of
    the acceleration lane if no gap comes, and may start again from a
    stop), and from the acceleration lane a lane change into the main lane
    as soon as :class:`GapRule` accepts the gap beside it, checked every
    frame. While it is still in the acceleration lane it aborts the change
    when a gap closes below the rule's minimum distances (a main-lane
    vehicle cut in, or the lag closed up). No other lane change."""

    rule = GapRule()
    lane_index: Any
    target_lane_index: Any

    def act(self, action: Any = None) -> None:
        super().act(action)
        if self.crashed or self.lane_index != ACCELERATION_LANE or self.target_lane_index != TARGET_LANE:
            return
        # Leaving the acceleration lane: follow the target lane's vehicles
        # only (IDMVehicle also brakes for the end of the lane it leaves,
        # which holds a merger that stopped there at a standstill).
        front, rear = self.road.neighbour_vehicles(self, TARGET_LANE)
        accel = self.acceleration(ego_vehicle=self, front_vehicle=front, rear_vehicle=rear)
        self.action["acceleration"] = float(min(max(accel, -self.ACC_MAX), self.ACC_MAX))

    def change_lane_policy(self) -> None:
        if self.lane_index != ACCELERATION_LANE:
            return
        lane = self.road.network.get_lane(TARGET_LANE)
        if not lane.is_reachable_from(self.position):
            return
        lead, lag = self.neighbours(lane)
        v = max(float(self.speed), 0.0)
        if self.target_lane_index == ACCELERATION_LANE:
            if self.rule.accepts(v, lead, lag):
                self.target_lane_index = TARGET_LANE
        elif (lead is not None and lead[0] < self.rule.lead_min_m) or (
            lag is not None and lag[0] < self.rule.lag_min_m
        ):
            self.target_lane_index = ACCELERATION_LANE

    def neighbours(self, lane: Any) -> tuple[tuple[float, float] | None, tuple[float, float] | None]:
        """(gap, speed) of the nearest vehicles ahead and behind in the
        target lane, bumper to bumper along it: every vehicle in that main
        lane, on any of its segments."""
        lead = lag = None
        target = main_lane_of(TARGET_LANE)
        for v in self.road.vehicles:
            if v is self or main_lane_of(v.lane_index) != target:
                continue
            ds, gap = lane_gap(lane, self, v)
            if ds >= 0 and (lead is None or gap < lead[0]):
                lead = (gap, float(v.speed))
            elif ds < 0 and (lag is None or gap < lag[0]):
                lag = (gap, float(v.speed))
        return lead, lag


def lane_gap(lane: Any, me: Any, other: Any) -> tuple[float, float]:
    """Where ``other`` is along ``lane`` from ``me`` (m, positive ahead; the
    centres' distance) and the bumper-to-bumper gap between them (m,
    negative when they overlap along the lane)."""
    ds = float(lane.local_coordinates(other.position)[0] - lane.local_coordinates(me.position)[0])
    return ds, abs(ds) - (other.LENGTH + me.LENGTH) / 2


def on_ramp(vehicle: Any) -> bool:
    """The vehicle is still on the access ramp or the acceleration lane."""
    return vehicle.lane_index in RAMP_LANES


PLANNERS = ("idm", "gap", "policy")


# The ego of ``idm`` and ``gap`` ignores the observation: the cheapest one
# (merge-v0's normalised Kinematics table takes most of a step's time).
UNUSED_OBSERVATION = {"type": "Kinematics", "normalize": False, "vehicles_count": 1, "features": ["x"]}


def env_config(planner: str) -> dict[str, Any]:
    """The ``mrldm-merge-v0`` configuration a planner drives in, all at 5
    decisions a second."""
    if planner in ("idm", "gap"):
        return {"ego": planner, "policy_frequency": 5, "observation": UNUSED_OBSERVATION}
    if planner == "policy":
        return policy_env_config()
    raise ValueError(f"planner {planner!r}: one of {', '.join(PLANNERS)}")


def policy_env_config() -> dict[str, Any]:
    """The configuration the ``policy`` ego is trained and run in: the
    action-driven ego with speeds down to a stop, 5 decisions a second."""
    return {
        "ego": "agent",
        "policy_frequency": 5,
        "action": {"type": "DiscreteMetaAction", "target_speeds": POLICY_TARGET_SPEEDS},
    }
