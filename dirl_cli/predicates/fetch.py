"""Atomic predicates of the Fetch world (paper, "Case Study: Fetch"; values of ORIGINAL.md).

Each predicate maps observations ``(..., 31)`` of :class:`~dirl_cli.envs.fetch.FetchSim`
to its quantitative value, positive exactly when it holds. Layout used: grip position
``s[0:3]``, object position ``s[3:6]``, gripper width ``s[9] + s[10]`` (the two finger
displacements), desired goal ``s[25:28]``.

* ``NearObj``    -||(grip - (object + (0, 0, 0.065)), width - 0.1)|| + 0.03: open, just above it.
* ``HoldingObj`` -||(grip - object, width - 0.045)|| + 0.03: around it, closed to its width.
* ``LiftedObj``  object_z - 0.45: above the table (the block rests at z ~ 0.425).
* ``ObjAt(goal)`` -||(goal - object, width - 0.045)|| + 0.05 for the episode's random goal;
  ``ObjAt(name)`` -||object - g|| + eps for a fixed goal ``g`` of the env file
  (``goals:``; eps from ``goal_eps:``, default 0.05); ``ObjAt([x, y, z])`` the same
  for a literal point, eps 0.05.

Norms are Euclidean over the listed coordinates.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from dirl_cli.errors import did_you_mean
from dirl_cli.predicates import NAME_OR_VECTOR, PredicateRegistry, QuantFn

REGISTRY = PredicateRegistry("fetch")

GRIP = slice(0, 3)
OBJECT = slice(3, 6)
GOAL = slice(25, 28)

NEAR_OFFSET = np.array([0.0, 0.0, 0.065])  # hover height of the open gripper above the block
NEAR_WIDTH = 0.1  # fully open
HOLD_WIDTH = 0.045  # closed on the 5 cm block
NEAR_EPS = 0.03
HOLD_EPS = 0.03
LIFT_Z = 0.45
GOAL_EPS = 0.05  # ObjAt default tolerance
RANDOM_GOAL = "goal"  # ObjAt(goal): the episode's desired goal


def _width(obs: np.ndarray) -> np.ndarray:
    return obs[..., 9] + obs[..., 10]


def _norm(diff: np.ndarray, extra: np.ndarray) -> np.ndarray:
    """|| (diff, extra) || with ``diff`` (..., 3) and ``extra`` (...,)."""
    return np.sqrt(np.sum(diff * diff, axis=-1) + extra * extra)


@REGISTRY.register("NearObj", doc="gripper wide open, 6.5 cm above the object (within 3 cm)")
def near_obj(args: tuple[Any, ...], envdef: Any) -> QuantFn:
    def f(obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        d = obs[..., GRIP] - (obs[..., OBJECT] + NEAR_OFFSET)
        return NEAR_EPS - _norm(d, _width(obs) - NEAR_WIDTH)

    return f


@REGISTRY.register("HoldingObj", doc="gripper at the object, closed to its width (within 3 cm)")
def holding_obj(args: tuple[Any, ...], envdef: Any) -> QuantFn:
    def f(obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        d = obs[..., GRIP] - obs[..., OBJECT]
        return HOLD_EPS - _norm(d, _width(obs) - HOLD_WIDTH)

    return f


@REGISTRY.register("LiftedObj", doc="object above z = 0.45 (the table top is at about 0.425)")
def lifted_obj(args: tuple[Any, ...], envdef: Any) -> QuantFn:
    def f(obs: np.ndarray) -> np.ndarray:
        return np.asarray(obs, dtype=np.float64)[..., 5] - LIFT_Z

    return f


def _is_vector(arg: Any) -> bool:
    return isinstance(arg, Sequence) and not isinstance(arg, str)


def _validate_obj_at(args: tuple[Any, ...], envdef: Any) -> str | None:
    (arg,) = args
    if _is_vector(arg):
        if len(arg) != 3:
            return f"ObjAt takes a point [x, y, z], got {len(arg)} coordinates"
        return None
    name = str(arg)
    goals = dict(getattr(envdef, "goals", {}) or {})
    if name == RANDOM_GOAL or name in goals:
        return None
    choices = [RANDOM_GOAL, *goals]
    return f"unknown goal `{name}`" + did_you_mean(name, choices)


def _fixed_goal(point: np.ndarray, eps: float) -> QuantFn:
    def f(obs: np.ndarray) -> np.ndarray:
        d = np.asarray(obs, dtype=np.float64)[..., OBJECT] - point
        return eps - np.sqrt(np.sum(d * d, axis=-1))

    return f


@REGISTRY.register(
    "ObjAt",
    [("goal", NAME_OR_VECTOR)],
    doc="object at `goal` (the episode's random goal), a named goal of the env file, or [x, y, z]",
    validate=_validate_obj_at,
)
def obj_at(args: tuple[Any, ...], envdef: Any) -> QuantFn:
    msg = _validate_obj_at(args, envdef)
    if msg is not None:
        raise ValueError(msg)
    (arg,) = args
    if _is_vector(arg):
        return _fixed_goal(np.asarray(arg, dtype=np.float64), GOAL_EPS)
    name = str(arg)
    if name != RANDOM_GOAL:
        point = np.asarray(envdef.goals[name], dtype=np.float64)
        eps = float((getattr(envdef, "goal_eps", {}) or {}).get(name, GOAL_EPS))
        return _fixed_goal(point, eps)

    def f(obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        return GOAL_EPS - _norm(obs[..., GOAL] - obs[..., OBJECT], _width(obs) - HOLD_WIDTH)

    return f
