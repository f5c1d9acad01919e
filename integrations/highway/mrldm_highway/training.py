"""``train-policy``: the benchmark's learned planner, a stable-baselines3
DQN trained briefly on highway-env's IDM traffic (docs/HIGHWAY.md, "The
planner benchmark"). Needs ``stable-baselines3`` and PyTorch, which the
rest of the package does not.

The training reward is this module's, for a merging ego (merge-v0's
reward is made for a main-lane ego): per decision ``0.1 * v / 30``; ``+1``
once, when the ego reaches the main lane; ``-2`` for a collision (which
ends the episode); ``-0.05`` per decision standing on the ramp.
"""

from __future__ import annotations

import contextlib
import io
import time
from pathlib import Path
from typing import Any

import gymnasium

from . import env as _env  # noqa: F401 (registers mrldm-merge-v0)
from .planners import on_ramp, policy_env_config

STANDING_MPS = 1.0


class MergeReward(gymnasium.Wrapper[Any, Any, Any, Any]):
    """The training reward above in place of merge-v0's."""

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        self.merged = False

    def reset(self, **kw: Any) -> Any:
        self.merged = False
        with contextlib.redirect_stdout(io.StringIO()):
            return self.env.reset(**kw)

    def step(self, action: Any) -> Any:
        # merge-v0 prints two lines a step (highway-env 1.10.1).
        with contextlib.redirect_stdout(io.StringIO()):
            obs, _, terminated, truncated, info = self.env.step(action)
        base: Any = self.env.unwrapped
        ego = base.vehicle
        reward = 0.1 * float(ego.speed) / 30.0
        if not self.merged and not on_ramp(ego):
            self.merged = True
            reward += 1.0
        if on_ramp(ego) and ego.speed < STANDING_MPS:
            reward -= 0.05
        if ego.crashed:
            reward -= 2.0
        return obs, reward, terminated, truncated, info


def train(out: Path, *, minutes: float, seed: int = 0) -> int:
    """Trains for ``minutes`` of wall time, saves to ``out``; returns the
    number of policy steps taken."""
    from stable_baselines3 import DQN
    from stable_baselines3.common.callbacks import BaseCallback

    class WallClock(BaseCallback):  # type: ignore[misc, unused-ignore]
        def __init__(self, seconds: float) -> None:
            super().__init__()
            self.deadline = time.monotonic() + seconds

        def _on_step(self) -> bool:
            return time.monotonic() < self.deadline

    env = MergeReward(gymnasium.make("mrldm-merge-v0", config={**policy_env_config(), "mrldm_lags": "idm"}))
    model = DQN(
        "MlpPolicy",
        env,
        policy_kwargs={"net_arch": [128, 128]},
        learning_rate=5e-4,
        buffer_size=20_000,
        learning_starts=500,
        batch_size=64,
        gamma=0.9,
        train_freq=1,
        gradient_steps=1,
        target_update_interval=100,
        exploration_fraction=0.5,
        seed=seed,
        device="cpu",
        verbose=0,
    )
    model.learn(total_timesteps=10_000_000, callback=WallClock(60.0 * minutes))
    out.parent.mkdir(parents=True, exist_ok=True)
    model.save(out)
    env.close()
    return int(model.num_timesteps)
