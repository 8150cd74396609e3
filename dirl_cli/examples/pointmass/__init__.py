"""A point mass on a plane: the worked example of docs/environments.md.

A complete ``kind: gymnasium`` environment for dirl in two small files: this gymnasium
``Env`` (with ``get_state``/``set_state``, so dirl can restore states) and
:mod:`dirl_cli.examples.pointmass.predicates` (its atomic predicates). The env file is
``envs/pointmass.yaml``; a task is ``specs/pointmass/two-goals.yaml`` (shipped as ``env: pointmass``).

Nothing here imports dirl: any gymnasium code can use the env.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["PointMassEnv"]


class PointMassEnv(gym.Env[np.ndarray, np.ndarray]):
    """A point mass on the square ``[-size, size]^2``, pushed by a bounded force.

    Observation = state = ``(x, y, vx, vy)``. An action ``a`` in ``[-1, 1]^2`` (clipped)
    changes the velocity and then the position::

        v' = (1 - friction) v + accel a,     p' = p + v'

    so the top speed is ``accel / friction`` (1 per step by default). A move that would
    leave the square stops at its edge, with that velocity component zeroed. Episodes
    start at rest, uniformly in ``start +- start_spread``. There is no reward and no
    termination: dirl's predicates and horizons decide what success is.

    Args:
        size: Half the side of the square.
        friction: Fraction of the velocity lost at every step, in (0, 1].
        accel: Velocity change of a full-force action.
        start: Centre of the start box.
        start_spread: Half the side of the start box.
        restorable: False hides :meth:`get_state`/:meth:`set_state` from dirl
            (``can_restore = False``), to try dirl's replay mode.
    """

    metadata = {"render_modes": []}  # noqa: RUF012 - gymnasium's convention

    def __init__(
        self,
        size: float = 5.0,
        friction: float = 0.5,
        accel: float = 0.5,
        start: tuple[float, float] = (0.0, 0.0),
        start_spread: float = 0.5,
        restorable: bool = True,
        render_mode: str | None = None,
    ):
        if render_mode is not None:
            raise ValueError(f"PointMassEnv has no render modes, got {render_mode!r}")
        if not 0.0 < friction <= 1.0:
            raise ValueError(f"friction must be in (0, 1], got {friction}")
        self.size = float(size)
        self.friction = float(friction)
        self.accel = float(accel)
        self.start = np.asarray(start, dtype=np.float64)
        self.start_spread = float(start_spread)
        self.can_restore = bool(restorable)
        top = self.accel / self.friction
        high = np.array([self.size, self.size, top, top])
        self.observation_space = spaces.Box(-high, high, dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._state = np.zeros(4)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        pos = self.start + self.np_random.uniform(-self.start_spread, self.start_spread, size=2)
        self._state = np.concatenate([np.clip(pos, -self.size, self.size), np.zeros(2)])
        return self._state.copy(), {}

    def step(self, action: np.ndarray):
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(2), -1.0, 1.0)
        pos, vel = self._state[:2], self._state[2:]
        vel = (1.0 - self.friction) * vel + self.accel * a
        new = pos + vel
        out = np.abs(new) > self.size
        vel = np.where(out, 0.0, vel)
        self._state = np.concatenate([np.clip(new, -self.size, self.size), vel])
        return self._state.copy(), 0.0, False, False, {}

    def get_state(self) -> np.ndarray:
        """The exact state ``(x, y, vx, vy)``; :meth:`set_state` restores it."""
        return self._state.copy()

    def set_state(self, state: np.ndarray) -> np.ndarray:
        """Put the mass in ``state`` (4,); returns the observation."""
        s = np.array(state, dtype=np.float64).reshape(-1)
        if s.shape != (4,):
            raise ValueError(f"a point-mass state has shape (4,), got {s.shape}")
        self._state = s
        return s.copy()
