"""A single rooms world as a gymnasium environment (imports gymnasium; import it lazily).

The batched simulator the learners use is :class:`dirl_cli.envs.rooms.RoomsSim`; this class
is for users and tools that expect the gymnasium API. It has no reward and never ends an
episode on its own: dirl's edges and horizons decide that. Nothing is registered with
gymnasium's registry; build it directly, or with :func:`make_env`.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from dirl_cli.envs.rooms.envdef import RoomsEnvDef
from dirl_cli.envs.rooms.sim import RoomsWorld


class RoomsEnv(gym.Env[np.ndarray, np.ndarray]):
    """The rooms world: observation = state = position ``(s0, s1)``, action ``(a0, a1)``.

    ``reset(seed=...)`` draws the start uniformly from the start room's centre box (or puts
    the agent at ``options["state"]``); ``step`` returns ``(obs, 0.0, False, False, {})``.
    :meth:`get_state` / :meth:`set_state` save and restore the exact state (the paper's
    Assumption 1).

    Args:
        envdef: The layout.
        render_mode: Must be None (the world is drawn with :mod:`dirl_cli.plots`).
    """

    def __init__(self, envdef: RoomsEnvDef, render_mode: str | None = None):
        if render_mode is not None:
            raise ValueError(f"RoomsEnv has no render modes, got {render_mode!r}")
        self.render_mode = render_mode
        self.world = RoomsWorld(envdef)
        self.observation_space = spaces.Box(self.world.low, self.world.high, dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._state: np.ndarray | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if options and options.get("state") is not None:
            self.set_state(options["state"])
        else:
            self._state = self.world.sample_initial(1, self.np_random)[0]
        return self._state.copy(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._state is None:
            raise gym.error.ResetNeeded("call reset before step")
        a = np.asarray(action, dtype=np.float64).reshape(1, 2)
        self._state = self.world.step_batch(self._state[None, :], a)[0]
        return self._state.copy(), 0.0, False, False, {}

    def get_state(self) -> np.ndarray:
        """The exact current state, shape (2,); :meth:`set_state` restores it."""
        if self._state is None:
            raise gym.error.ResetNeeded("call reset before get_state")
        return self._state.copy()

    def set_state(self, state: np.ndarray) -> np.ndarray:
        """Put the agent at ``state`` (2,), which must be free; returns the observation."""
        s = np.array(state, dtype=np.float64)
        if s.shape != (2,):
            raise ValueError(f"a rooms state has shape (2,), got {s.shape}")
        if not self.world.is_free(s)[0]:
            raise ValueError(f"state ({s[0]:g}, {s[1]:g}) is inside a wall or outside the grid")
        self._state = s
        return s.copy()


def make_env(envdef: RoomsEnvDef) -> RoomsEnv:
    """A single-copy gymnasium environment of this layout."""
    return RoomsEnv(envdef)
