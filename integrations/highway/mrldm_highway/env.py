"""``mrldm-merge-v0``: highway-env's merge road with the ego on the access
ramp and the main-lane vehicles driven by mrldm lags (docs/HIGHWAY.md).

Each simulation frame, before any vehicle acts, the road sends one snapshot
of every vehicle on the merge road to ``mrldm serve`` (the Python kit over
shared memory, with a deadline): the main-lane vehicles ``CONTROLLED``, the
vehicles on the ramp ``MERGING``. Each main-lane vehicle then keeps
highway-env's lateral control (MOBIL lane changes and steering) and takes
its acceleration from the answer; a vehicle the service does not answer (a
timeout, a refused snapshot, a non-ok status) uses highway-env's own IDM
acceleration for that frame, and is counted.
"""

from __future__ import annotations

import itertools
import math
import os
import time
import warnings
from collections.abc import Callable
from typing import Any

import mrldm as ipc
from highway_env.envs.merge_env import MergeEnv
from highway_env.road.road import Road
from highway_env.vehicle.behavior import IDMVehicle
from mrldm.service import Service, ServiceError, profile_index, wait_for

from .frame import RAMP_LANES, Frame
from .planners import GapAcceptanceVehicle

# Decision colours (RGB) for the rendering: the kit's, as every mrldm
# picture draws them.
COLOURS = {name: rgb for name, rgb in ipc.DECISION_RGB.items() if name != "none"}
DECISIONS = {code: name for code, name in ipc.DECISIONS.items() if name != "none"}
# The bit set in the wire id of a lane-changing vehicle's shadow in its
# target lane (wire ids of vehicles are 1, 2, ...).
SHADOW_ID = 1 << 40


# Environments made in this process, for their default prefixes.
_ENVIRONMENTS = itertools.count(1)
# The services this process started, by prefix, and how many links use
# each: two environments given one prefix on purpose share its service,
# and it stops when the last of them closes.
_SHARED: dict[str, tuple[Service, int]] = {}


class Link:
    """The connection to ``mrldm serve`` under ``prefix``, started here when
    none answers (and then stopped when the last link of this process that
    uses it closes)."""

    def __init__(self, prefix: str, config: str | None, mrldm_bin: str | None, start: bool) -> None:
        self.prefix, self.config, self.mrldm_bin, self.start = prefix, config, mrldm_bin, start
        self.host: ipc.Host | None = ipc.Host(prefix, max_agents=256)
        self.service: Service | None = None
        self.restarts = 0
        try:
            self._connect()
        except BaseException:
            self.close()
            raise

    def _connect(self) -> None:
        assert self.host is not None
        shared = _SHARED.get(self.prefix)
        if shared is not None and shared[0].alive():
            self.service = shared[0]
            _SHARED[self.prefix] = (shared[0], shared[1] + 1)
        elif self.start and not self.host.service_connected():
            self.service = Service(self.prefix, self.mrldm_bin, self.config, wait_mode="event")
            _SHARED[self.prefix] = (self.service, 1)
        wait_for(self.host, self.service)

    def alive(self) -> bool:
        """Whether the service answers: the one this process started is
        running, or some service subscribes to the prefix."""
        if self.service is not None:
            return self.service.alive()
        return bool(self.host is not None and self.host.service_connected())

    def why_dead(self) -> str:
        """What is known of a dead service, for a warning."""
        if self.service is not None and not self.service.alive():
            why = self.service.reason()
            return f"mrldm serve exited with status {self.service.proc.returncode}" + (f": {why}" if why else "")
        return f"no mrldm service subscribes to prefix {self.prefix!r} any more"

    def _release(self) -> None:
        """This link's share of the service given back; the service stopped
        when it was the last."""
        if self.service is None:
            return
        service, users = _SHARED.get(self.prefix, (self.service, 1))
        if service is self.service and users > 1:
            _SHARED[self.prefix] = (service, users - 1)
        else:
            _SHARED.pop(self.prefix, None)
            self.service.close()
        self.service = None

    def restart(self) -> None:
        """A new service for a dead one (when this link may start one)."""
        self._release()
        if self.host is not None:
            # The dead service's ports would count as connected.
            self.host.cleanup_dead_nodes()
        self.restarts += 1
        self._connect()

    def close(self) -> None:
        """Closes the host, then gives back this link's share of the service."""
        if self.host is not None:
            self.host.close()
            self.host = None
        self._release()


class MrldmRoad(Road):  # type: ignore[misc]
    """A road whose main-lane vehicles get their accelerations from mrldm,
    one round trip per simulation frame."""

    def __init__(self, *args: Any, link: Link | None, frame: Frame, profile: int, deadline_s: float, **kw: Any) -> None:
        super().__init__(*args, **kw)
        self.link = link
        self.frame = frame
        self.profile = profile
        self.deadline_s = deadline_s
        self.dt = 1.0 / 15.0
        self.time_s = 0.0
        self.sequence = 0
        self.answers: dict[int, ipc.AgentCommand] = {}
        self.counts = {
            "frames": 0,
            "timeouts": 0,
            "refused": 0,
            "fallback_vehicle_frames": 0,
            "answered": 0,
            # Frames sent while the service was found dead.
            "service_lost_frames": 0,
        }
        self.warned_dead = False
        self.decisions: dict[int, str] = {}
        # Wall time spent building snapshots and waiting for answers, s.
        self.exchange_s = 0.0
        # Wire ids, 1, 2, ... in the order vehicles are first seen: the same
        # episode seed gives the same ids, so the same decisions (the
        # model's random stream is keyed by seed and agent id).
        self.wire_ids: dict[int, int] = {}
        # Called each frame after the exchange, before the vehicles act
        # (the planner benchmark's measurements).
        self.observers: list[Callable[[MrldmRoad], None]] = []

    def wire_id(self, vehicle: Any) -> int:
        """The vehicle's wire id in this episode."""
        return self.wire_ids.setdefault(id(vehicle), len(self.wire_ids) + 1)

    def act(self) -> None:
        """One exchange with the service, then every vehicle acts."""
        started = time.perf_counter()
        self.exchange()
        self.exchange_s += time.perf_counter() - started
        for observe in self.observers:
            observe(self)
        super().act()

    def exchange(self) -> None:
        """The snapshot of this frame sent, the answers kept by vehicle id
        (none without a link: highway-env's IDM drives everyone)."""
        self.answers = {}
        if self.link is None:
            return
        agents = []
        for v in self.vehicles:
            lane = self.frame.wire_lane(v.lane_index)
            if lane is None:
                continue
            s, d = self.frame.to_frame(v.position)
            flags = ipc.MERGING if v.lane_index in RAMP_LANES else 0
            if isinstance(v, MrldmVehicle):
                flags |= ipc.CONTROLLED
            a = v.action.get("acceleration", 0.0) if isinstance(v.action, dict) else 0.0
            state = ipc.AgentState(
                id=self.wire_id(v),
                lane=lane,
                flags=flags,
                profile=self.profile if flags & ipc.CONTROLLED else 0,
                s_m=s + v.LENGTH / 2 * math.cos(v.heading),
                d_m=d,
                v_mps=max(0.0, float(v.speed)),
                a_mps2=float(a),
                length_m=v.LENGTH,
                width_m=v.WIDTH,
            )
            agents.append(state)
            # A lane change between main lanes, from the frame it starts:
            # the vehicle also stands in its target lane (a shadow, answered
            # for by no one), so the lags there see it at once.
            target = self.frame.wire_lane(getattr(v, "target_lane_index", v.lane_index))
            if target is not None and target != lane and v.lane_index not in RAMP_LANES:
                shadow = ipc.AgentState.from_buffer_copy(state)
                shadow.id, shadow.lane, shadow.flags, shadow.profile = self.wire_id(v) | SHADOW_ID, target, 0, 0
                agents.append(shadow)
        self.sequence += 1
        header = self.frame.header()
        header.sequence, header.time_s, header.dt_s = self.sequence, self.time_s, self.dt
        self.time_s += self.dt
        self.answers = {}
        self.counts["frames"] += 1
        array = (ipc.AgentState * len(agents))(*agents)
        if self.link.host is None:
            raise RuntimeError("mrldm-merge-v0: the environment is closed; make a new one")
        try:
            h, commands = self.link.host.step(header, array, self.deadline_s)
        except ipc.Timeout:
            self.counts["timeouts"] += 1
            if not self.link.alive():
                self.counts["service_lost_frames"] += 1
                if not self.warned_dead:
                    self.warned_dead = True
                    warnings.warn(
                        f"mrldm-merge-v0: {self.link.why_dead()}; the lags drive highway-env's IDM until "
                        "the next reset(), which starts a new service (counted in info['mrldm'])",
                        RuntimeWarning,
                        stacklevel=2,
                    )
            return
        if h.status & ipc.HELD_SNAPSHOT:
            self.counts["refused"] += 1
            return
        self.answers = {c.id: c for c in commands}

    def command(self, vehicle: Any) -> ipc.AgentCommand | None:
        """The answer for ``vehicle`` this frame, if it is an ok one."""
        c = self.answers.get(self.wire_id(vehicle))
        if c is None or c.status != 0 or not math.isfinite(c.accel_mps2):
            return None
        return c


class MrldmVehicle(IDMVehicle):  # type: ignore[misc]
    """A main-lane vehicle: highway-env's lateral control, mrldm's
    longitudinal one (highway-env's IDM when not answered)."""

    def act(self, action: Any = None) -> None:
        super().act(action)
        if self.crashed:
            return
        road: MrldmRoad = self.road
        c = road.command(self)
        if c is None:
            if road.link is not None:
                road.counts["fallback_vehicle_frames"] += 1
            return
        road.counts["answered"] += 1
        # Within highway-env's own limits, as its IDM's commands are.
        self.action["acceleration"] = float(max(-self.ACC_MAX, min(self.ACC_MAX, c.accel_mps2)))
        decision = DECISIONS.get(c.decision, "")
        if decision:
            road.decisions[road.wire_id(self)] = decision
        self.color = COLOURS.get(decision)


class MrldmMergeEnv(MergeEnv):  # type: ignore[misc]
    """``merge-v0``'s road with the ego on the access ramp and mrldm lags on
    the main road. ``profile`` names the lags' driver profile (the service's
    profiles: default, polite, cooperative, aggressive, passive, or those of
    ``mrldm_config``); ``ego="idm"`` makes the ego highway-env's IDM/MOBIL
    vehicle instead of the action-driven one, ``ego="gap"`` the rule-based
    gap-acceptance merger of :mod:`mrldm_highway.planners`. An episode ends
    when the ego crashes or passes x = 370 m (merge-v0's rule), and is
    truncated after ``duration`` seconds (merge-v0 never truncates: an ego
    standing at the end of the ramp would wait forever)."""

    road: Any

    def __init__(
        self,
        config: dict[str, Any] | None = None,
        render_mode: str | None = None,
        profile: str | None = None,
        prefix: str | None = None,
        ego: str | None = None,
    ) -> None:
        config = dict(config or {})
        if profile is not None:
            config["mrldm_profile"] = profile
        if prefix is not None:
            config["mrldm_prefix"] = prefix
        if ego is not None:
            config["ego"] = ego
        self.link: Link | None = None
        self.closed = False
        super().__init__(config, render_mode)

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        cfg: dict[str, Any] = super().default_config()
        cfg.update(
            {
                "mrldm_prefix": None,  # None: mrldm-highway-<pid>-<n>, one per environment
                "mrldm_profile": "default",
                "mrldm_config": None,  # a mrldm serve configuration (its profiles)
                "mrldm_bin": None,
                "mrldm_deadline_s": 0.01,
                "mrldm_start_service": True,
                # "service": mrldm lags over shared memory; "idm": the same
                # scene with highway-env's IDM for every main-lane vehicle.
                "mrldm_lags": "service",
                "ego": "agent",  # or "idm", "gap"
                "main_vehicles": 6,
                "duration": 40.0,  # s
            }
        )
        return cfg

    def _link(self) -> Link | None:
        if self.config["mrldm_lags"] == "idm":
            return None
        self.closed = False
        if self.link is None:
            prefix = self.config["mrldm_prefix"] or f"mrldm-highway-{os.getpid()}-{next(_ENVIRONMENTS)}"
            self.link = Link(
                prefix, self.config["mrldm_config"], self.config["mrldm_bin"], self.config["mrldm_start_service"]
            )
        elif not self.link.alive():
            why = self.link.why_dead()
            if not self.link.start:
                raise ServiceError(f"mrldm-merge-v0: {why}, and mrldm_start_service is off")
            warnings.warn(f"mrldm-merge-v0: {why}; starting a new service", RuntimeWarning, stacklevel=3)
            self.link.restart()
        return self.link

    def _make_road(self) -> None:
        super()._make_road()
        base: Any = self.road
        frame = Frame.of(base.network)
        profile = profile_index(self.config["mrldm_profile"], self.config["mrldm_config"])
        link = self._link()
        if link is not None and link.host is not None:
            # A new episode is a new session: the service forgets the last
            # one's vehicles, and its sequence numbers start again.
            link.host.session = int.from_bytes(os.urandom(8), "little")
        road = MrldmRoad(
            network=base.network,
            np_random=self.np_random,
            record_history=self.config["show_trajectories"],
            link=link,
            frame=frame,
            profile=profile,
            deadline_s=float(self.config["mrldm_deadline_s"]),
        )
        road.objects = base.objects
        self.road = road

    def _make_vehicles(self) -> None:
        road = self.road
        ramp = road.network.get_lane(("j", "k", 0))
        kind = self.config["ego"]
        if kind in ("idm", "gap"):
            cls = GapAcceptanceVehicle if kind == "gap" else IDMVehicle
            ego = cls(road, ramp.position(110, 0), speed=20)
            ego.target_speed = 30
        elif kind != "agent":
            raise ValueError(f"ego {kind!r}: one of agent, idm, gap")
        else:
            ego = self.action_type.vehicle_class(road, ramp.position(110, 0), speed=20)
        road.vehicles.append(ego)
        rng = self.np_random
        for k in range(int(self.config["main_vehicles"])):
            lane = road.network.get_lane(("a", "b", int(rng.integers(2))))
            x = 10.0 + 25.0 * k + rng.uniform(-4, 4)
            road.vehicles.append(MrldmVehicle(road, lane.position(x, 0), speed=27.0 + rng.uniform(-2, 2)))
        self.vehicle = ego

    def _is_terminated(self) -> bool:
        return bool(self.vehicle.crashed or self.vehicle.position[0] > 370)

    def _is_truncated(self) -> bool:
        return bool(self.time >= float(self.config["duration"]))

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self.closed:
            raise RuntimeError("mrldm-merge-v0: step() after close(); reset() opens the environment again")
        obs, reward, terminated, truncated, info = super().step(action)
        road: MrldmRoad = self.road
        link = road.link
        info["mrldm"] = {
            "decisions": {str(k): v for k, v in road.decisions.items()},
            "counts": dict(road.counts),
            "exchange_s": road.exchange_s,
            # Every vehicle that has crashed, the ego included, by wire id.
            "crashed": [str(road.wire_id(v)) for v in road.vehicles if v.crashed],
            "service_alive": link.alive() if link is not None else None,
            "service_restarts": link.restarts if link is not None else 0,
        }
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        super().close()
        self.closed = True
        if self.link is not None:
            self.link.close()
            self.link = None
