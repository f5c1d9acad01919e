"""The planner benchmark: ego merge planners against main-lane traffic of
highway-env's IDM and of mrldm's driver profiles, the same seeds for every
pair (docs/HIGHWAY.md, "The planner benchmark").

Each episode is measured frame by frame (15 a second) by an observer on the
road: whether and when the ego merged, whether it crashed, whether it came
to a stop on the ramp, the smallest time to collision with a vehicle in the
main lane it drives in or moves into, and the smallest time gap to the
vehicles ahead of and behind it once merged.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from mrldm.service import profile_names

from . import env as _env  # noqa: F401 (registers mrldm-merge-v0)
from .env import MrldmRoad
from .frame import main_lane_of
from .planners import PLANNERS, env_config, lane_gap, on_ramp

# A vehicle this slow on the ramp has stopped: a forced stop.
STOP_SPEED_MPS = 1.0
# Only vehicles this close along the lane count for TTC and time gaps, m.
NEAR_M = 100.0
# A conflict: a time to collision below this, s (a common threshold).
CONFLICT_TTC_S = 1.5
# How long a frame waits for the service's answer, s. A benchmark is not
# real time: a generous deadline keeps a loaded machine from turning answers
# into IDM fallbacks, so the same seeds give the same episodes.
DEADLINE_S = 1.0


@dataclass
class Episode:
    """What one episode measured (one CSV row)."""

    planner: str
    traffic: str
    seed: int
    merged: bool = False
    crashed: bool = False
    forced_stop: bool = False
    time_to_merge_s: float = math.nan
    min_ttc_s: float = math.inf
    min_time_gap_s: float = math.inf
    duration_s: float = 0.0
    # Main-lane vehicle frames driven by highway-env's IDM for want of an
    # answer (0 unless the service missed the deadline or refused a frame).
    fallbacks: int = 0
    # Vehicles other than the ego that crashed (lag with lag, or with the ego).
    collisions: int = 0
    # Frames sent while the service was dead (their lags drove IDM).
    service_lost_frames: int = 0
    lag_decisions: dict[str, int] = field(default_factory=dict)

    def row(self) -> dict[str, Any]:
        r = dataclasses.asdict(self)
        decisions = r.pop("lag_decisions")
        r["lag_decisions"] = " ".join(f"{k}:{v}" for k, v in sorted(decisions.items()))
        return r


class Observer:
    """Measures the ego each frame (called by :class:`MrldmRoad`)."""

    def __init__(self, episode: Episode, ego: Any, dt: float) -> None:
        self.episode = episode
        self.ego = ego
        self.dt = dt
        self.frames = 0

    def __call__(self, road: MrldmRoad) -> None:
        ego, e = self.ego, self.episode
        t = self.frames * self.dt
        self.frames += 1
        e.duration_s = t
        e.crashed = e.crashed or bool(ego.crashed)
        ramp = on_ramp(ego)
        if ramp and ego.speed < STOP_SPEED_MPS:
            e.forced_stop = True
        if not ramp and not e.merged:
            e.merged, e.time_to_merge_s = True, t
        if ramp and ego.target_lane_index == ego.lane_index:
            return  # not moving into a main lane: nothing to measure yet
        # On the ramp, the main lane it moves into; merged, its own lane and
        # the one it may be changing to.
        # Main lanes as a whole: highway-env splits each into segments, and
        # a vehicle on the segment before is in the same lane.
        lanes = (
            {main_lane_of(ego.target_lane_index)}
            if ramp
            else {main_lane_of(ego.lane_index), main_lane_of(ego.target_lane_index)}
        )
        lanes.discard(None)
        lane = road.network.get_lane(ego.target_lane_index if ramp else ego.lane_index)
        for v in road.vehicles:
            if v is ego or main_lane_of(v.lane_index) not in lanes:
                continue
            ds, gap = lane_gap(lane, ego, v)
            if abs(ds) > NEAR_M:
                continue
            behind_v, ahead_v = (ego, v) if ds >= 0 else (v, ego)
            closing = float(behind_v.speed - ahead_v.speed)
            if closing > 0:
                e.min_ttc_s = min(e.min_ttc_s, max(gap, 0.0) / closing)
            if not ramp and behind_v.speed > 0.5:
                e.min_time_gap_s = min(e.min_time_gap_s, max(gap, 0.0) / float(behind_v.speed))


Policy = Callable[[Any], Any]


def run_episode(env: Any, planner: str, traffic: str, seed: int, policy: Policy | None) -> Episode:
    """One episode of ``env`` from ``seed``; ``policy`` maps an observation
    to an action (the ``policy`` planner), else the ego drives itself."""
    episode = Episode(planner, traffic, seed)
    obs, _ = env.reset(seed=seed)
    base = env.unwrapped
    road: MrldmRoad = base.road
    road.observers.append(Observer(episode, base.vehicle, 1.0 / base.config["simulation_frequency"]))
    done = False
    info: dict[str, Any] = {}
    while not done:
        action = policy(obs) if policy is not None else 1  # IDLE: ignored by a self-driving ego
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    # The observer runs at the start of each frame: the last frame's crash
    # or merge is read here.
    episode.crashed = episode.crashed or bool(base.vehicle.crashed)
    if not episode.merged and not on_ramp(base.vehicle):
        episode.merged, episode.time_to_merge_s = True, base.time
    counts = info.get("mrldm", {}).get("counts", {})
    episode.fallbacks = int(counts.get("fallback_vehicle_frames", 0))
    episode.service_lost_frames = int(counts.get("service_lost_frames", 0))
    episode.collisions = sum(bool(v.crashed) for v in base.road.vehicles if v is not base.vehicle)
    decisions = info.get("mrldm", {}).get("decisions", {})
    for d in decisions.values():
        episode.lag_decisions[d] = episode.lag_decisions.get(d, 0) + 1
    return episode


def traffic_config(traffic: str, mrldm_config: str | None) -> dict[str, Any]:
    """``idm``: highway-env's IDM main-lane vehicles; ``population``:
    profile 0 of ``mrldm_config`` (a calibrated population); otherwise a
    mrldm profile by name, of ``mrldm_config`` if it has it, else built in."""
    if traffic == "idm":
        return {"mrldm_lags": "idm"}
    if traffic == "population":
        if mrldm_config is None:
            raise ValueError("traffic population needs --mrldm-config (a calibrated population's configuration)")
        return {"mrldm_config": mrldm_config, "mrldm_profile": profile_names(mrldm_config)[0]}
    # A profile of the configuration when it has one of that name, else a
    # built-in one (a population's configuration holds only the population).
    own = mrldm_config is not None and traffic in profile_names(mrldm_config)
    return {"mrldm_profile": traffic, "mrldm_config": mrldm_config if own else None}


def load_policy(path: str) -> Policy:
    """A stable-baselines3 DQN saved by ``train-policy`` (imported only here:
    the rest of the benchmark needs no PyTorch)."""
    from stable_baselines3 import DQN

    model = DQN.load(path, device="cpu")

    def act(obs: Any) -> Any:
        action, _ = model.predict(obs, deterministic=True)
        return int(action)

    return act


def run(
    planners: Sequence[str],
    traffics: Sequence[str],
    episodes: int,
    out: Path,
    *,
    first_seed: int = 0,
    policy_path: str | None = None,
    mrldm_config: str | None = None,
    mrldm_bin: str | None = None,
    prefix: str | None = None,
    progress: Callable[[str], None] = print,
) -> list[Episode]:
    """Every planner against every traffic, ``episodes`` seeds each, rows
    written to ``out/episodes.csv`` as they come."""
    for p in planners:
        if p not in PLANNERS:
            raise ValueError(f"planner {p!r}: one of {', '.join(PLANNERS)}")
    if "policy" in planners and policy_path is None:
        raise ValueError("planner policy needs --policy (a model saved by train-policy)")
    policy = load_policy(policy_path) if policy_path is not None and "policy" in planners else None
    out.mkdir(parents=True, exist_ok=True)
    prefix = prefix or f"mrldm-planners-{os.getpid()}"
    results: list[Episode] = []
    with open(out / "episodes.csv", "w", newline="") as f:
        writer: csv.DictWriter[str] | None = None
        for traffic in traffics:
            for planner in planners:
                config = {
                    **env_config(planner),
                    **traffic_config(traffic, mrldm_config),
                    "mrldm_bin": mrldm_bin,
                    "mrldm_deadline_s": DEADLINE_S,
                }
                started = time.perf_counter()
                # The unused observation is outside the declared space.
                env = gymnasium.make("mrldm-merge-v0", prefix=prefix, config=config, disable_env_checker=True)
                try:
                    for k in range(episodes):
                        # merge-v0 prints two lines a step (highway-env 1.10.1).
                        with contextlib.redirect_stdout(io.StringIO()):
                            e = run_episode(
                                env, planner, traffic, first_seed + k, policy if planner == "policy" else None
                            )
                        results.append(e)
                        row = e.row()
                        if writer is None:
                            writer = csv.DictWriter(f, fieldnames=list(row))
                            writer.writeheader()
                        writer.writerow(row)
                        f.flush()
                finally:
                    env.close()
                progress(f"{planner:>6} vs {traffic:<12} {episodes} episodes in {time.perf_counter() - started:.0f} s")
    return results


@dataclass
class Summary:
    """One planner against one traffic."""

    planner: str
    traffic: str
    episodes: int
    merged: float
    crashed: float
    # Share of episodes in which any vehicle other than the ego crashed.
    other_crashed: float
    forced_stop: float
    conflict: float
    time_to_merge_p50_s: float
    min_ttc_p10_s: float
    min_ttc_p50_s: float
    min_time_gap_p10_s: float
    min_time_gap_p50_s: float


def summarise(episodes: Sequence[Episode]) -> list[Summary]:
    """Shares and percentiles by (planner, traffic), in first-seen order."""
    groups: dict[tuple[str, str], list[Episode]] = {}
    for e in episodes:
        groups.setdefault((e.planner, e.traffic), []).append(e)

    def pct(values: list[float], q: float) -> float:
        finite = [v for v in values if math.isfinite(v)]
        return float(np.percentile(finite, q)) if finite else math.nan

    out = []
    for (planner, traffic), es in groups.items():
        n = len(es)
        out.append(
            Summary(
                planner,
                traffic,
                n,
                merged=sum(e.merged and not e.crashed for e in es) / n,
                crashed=sum(e.crashed for e in es) / n,
                other_crashed=sum(e.collisions > 0 for e in es) / n,
                forced_stop=sum(e.forced_stop for e in es) / n,
                conflict=sum(e.min_ttc_s < CONFLICT_TTC_S for e in es) / n,
                time_to_merge_p50_s=pct([e.time_to_merge_s for e in es], 50),
                min_ttc_p10_s=pct([e.min_ttc_s for e in es], 10),
                min_ttc_p50_s=pct([e.min_ttc_s for e in es], 50),
                min_time_gap_p10_s=pct([e.min_time_gap_s for e in es], 10),
                min_time_gap_p50_s=pct([e.min_time_gap_s for e in es], 50),
            )
        )
    return out


def read_episodes(path: Path) -> list[Episode]:
    """Episodes back from ``episodes.csv``."""
    out = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            decisions = dict(kv.split(":") for kv in r["lag_decisions"].split()) if r["lag_decisions"] else {}
            out.append(
                Episode(
                    r["planner"],
                    r["traffic"],
                    int(r["seed"]),
                    merged=r["merged"] == "True",
                    crashed=r["crashed"] == "True",
                    forced_stop=r["forced_stop"] == "True",
                    time_to_merge_s=float(r["time_to_merge_s"]),
                    min_ttc_s=float(r["min_ttc_s"]),
                    min_time_gap_s=float(r["min_time_gap_s"]),
                    duration_s=float(r["duration_s"]),
                    fallbacks=int(r["fallbacks"]),
                    collisions=int(r.get("collisions") or 0),
                    service_lost_frames=int(r.get("service_lost_frames") or 0),
                    lag_decisions={k: int(v) for k, v in decisions.items()},
                )
            )
    return out
