"""A Gymnasium adapter of :class:`twin.env.TeleopEnv`: :class:`GymTeleopEnv`.

The spaces are the dm_env specs' own, in physical units (docs/env.md): the observation a
``spaces.Dict`` of unbounded float64 ``Box`` es named as the controller interface's
arguments, the action a float64 ``Box`` between the side's limits (not normalised to
[-1, 1]: ``check_env`` warns about that, and about the infinite observation bounds).
An episode ends by truncation (the scenario's duration is a time limit), never by
termination.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from numpy.typing import ArrayLike

from .teleop_env import ControllerLike, TeleopEnv


class GymTeleopEnv(gym.Env):
    """One side of the twin as a ``gymnasium.Env`` (one step = one 1 ms tick).

    Args:
        scenario, params, side, ticks, other, reward, log_dir: as :class:`TeleopEnv`'s.
        seed: seeds the episodes until ``reset(seed=...)`` reseeds them; None: drawn from
            the operating system's entropy (Gymnasium's convention).

    Each ``reset`` runs a fresh loop seeded by the next number of the environment's
    generator, which ``reset(seed=s)`` reseeds: the same ``s`` gives the same episode.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, scenario: str = "free-motion",
                 params: Mapping[str, object] | Iterable[str] | None = None,
                 side: str = "slave", seed: int | None = None, ticks: int | None = None,
                 other: ControllerLike | None = None,
                 reward: str | None = "default",
                 log_dir: str | os.PathLike | None = None) -> None:
        self.env = TeleopEnv(scenario, params, side, ticks=ticks, other=other, reward=reward,
                             log_dir=log_dir)
        spec = self.env.action_spec()
        self.action_space = spaces.Box(spec.minimum, spec.maximum, spec.shape, np.float64)
        self.observation_space = spaces.Dict(
            {k: spaces.Box(-np.inf, np.inf, s.shape, np.float64)
             for k, s in self.env.observation_spec().items()})
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(seed)

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        ts = self.env.reset(episode_seed=int(self.np_random.integers(0, 2**31 - 1)))
        return ts.observation, {}

    def step(self, action: ArrayLike) -> tuple[dict, float, bool, bool, dict]:
        if self.env.loop is None:
            raise RuntimeError("step: call reset() first")
        ts = self.env.step(action)
        return ts.observation, float(ts.reward), False, ts.last(), {}

    def close(self) -> None:
        self.env.close()
