"""Atomic predicates and state functions of :func:`dirl_cli.examples.pointmaze.make`.

* ``at(cx, cy)``: the ball is within ``RADIUS`` of ``(cx, cy)``; value
  ``RADIUS - ||(x, y) - (cx, cy)||``, a :class:`~dirl_cli.predicates.program.Program` (so
  it exports).
* ``get_state(env)`` / ``set_state(env, state)``: the ball's ``qpos`` and ``qvel`` (the
  maze's own MuJoCo model); ``set_state`` returns the observation.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dirl_cli.predicates import NUMBER, PredicateRegistry
from dirl_cli.predicates.program import Program, obs, sqrt

REGISTRY = PredicateRegistry("pointmaze")
OBSERVATION = ["x", "y", "vx", "vy"]
RADIUS = 0.4


@REGISTRY.register("at", [("cx", NUMBER), ("cy", NUMBER)], doc=f"within {RADIUS} of (cx, cy)")
def at(args: tuple[Any, ...], envdef: Any) -> Program:
    dx, dy = obs(0) - float(args[0]), obs(1) - float(args[1])
    return Program(RADIUS - sqrt(dx * dx + dy * dy), f"at({args[0]}, {args[1]})")


def get_state(env: Any) -> np.ndarray:
    data = env.point_env.data
    return np.concatenate([data.qpos, data.qvel]).astype(np.float64)


def set_state(env: Any, state: np.ndarray) -> np.ndarray:
    point = env.point_env
    s = np.asarray(state, dtype=np.float64)
    point.set_state(s[:2], s[2:4])  # gymnasium's MujocoEnv.set_state: qpos, qvel, mj_forward
    return np.concatenate([point.data.qpos, point.data.qvel]).copy()
