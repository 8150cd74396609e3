"""PointMaze U-maze brought in the Python way: a factory and a predicates module.

The same world as the YAML-only ``envs/pointmaze-umaze.yaml`` (docs/environments.md), as
a user writes it without dirl's YAML keys: :func:`make` builds gymnasium-robotics'
``PointMaze_UMaze-v3`` (the ball starting in the bottom-left cell) and returns its
``observation`` entry ``(x, y, vx, vy)``; :mod:`dirl_cli.examples.pointmaze.predicates`
declares ``at(cx, cy)`` and saves/restores the ball's MuJoCo state (``qpos``, ``qvel``).
Needs the fetch extra (``pip install "dirl[fetch]"``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["make"]


class _Observation(gym.ObservationWrapper):
    """The ``observation`` entry of the maze's Dict observation, and a fixed start cell."""

    def __init__(self, env: gym.Env, reset_cell: tuple[int, int]):
        super().__init__(env)
        self.observation_space = env.observation_space["observation"]
        self.reset_cell = np.asarray(reset_cell)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        return super().reset(seed=seed, options={"reset_cell": self.reset_cell, **(options or {})})

    def observation(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        return observation["observation"]


def make(reset_cell: tuple[int, int] = (3, 1)) -> gym.Env:
    """PointMaze_UMaze-v3, continuing, the ball starting in ``reset_cell`` (dirl switches the
    id's own ``TimeLimit`` off: its horizons apply)."""
    import contextlib
    import io

    with contextlib.redirect_stderr(io.StringIO()):  # a notice about Adroit reward versions
        import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)
    env = gym.make(
        "PointMaze_UMaze-v3",
        continuing_task=True,
        reset_target=False,
        disable_env_checker=True,
    )
    return _Observation(env, reset_cell)
