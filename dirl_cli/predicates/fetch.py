"""Atomic predicates of the Fetch world (paper, "Case Study: Fetch"; the original code's values).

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

Norms are Euclidean over the listed coordinates, summed left to right. Each predicate is a
:class:`~dirl_cli.predicates.program.Program` (training, export and verification read it).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from dirl_cli.core.errors import did_you_mean
from dirl_cli.predicates import NAME_OR_VECTOR, PredicateRegistry, QuantFn
from dirl_cli.predicates.program import Expr, Program, norm, obs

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


def _coords(s: slice) -> list[Expr]:
    return [obs(i) for i in range(s.start, s.stop)]


def _width() -> Expr:
    return obs(9) + obs(10)


@REGISTRY.register("NearObj", doc="gripper wide open, 6.5 cm above the object (within 3 cm)")
def near_obj(args: tuple[Any, ...], envdef: Any) -> QuantFn:
    d = [
        g - (o + float(c))
        for g, o, c in zip(_coords(GRIP), _coords(OBJECT), NEAR_OFFSET, strict=True)
    ]
    return Program(NEAR_EPS - norm([*d, _width() - NEAR_WIDTH]), "NearObj")


@REGISTRY.register("HoldingObj", doc="gripper at the object, closed to its width (within 3 cm)")
def holding_obj(args: tuple[Any, ...], envdef: Any) -> QuantFn:
    d = [g - o for g, o in zip(_coords(GRIP), _coords(OBJECT), strict=True)]
    return Program(HOLD_EPS - norm([*d, _width() - HOLD_WIDTH]), "HoldingObj")


@REGISTRY.register("LiftedObj", doc="object above z = 0.45 (the table top is at about 0.425)")
def lifted_obj(args: tuple[Any, ...], envdef: Any) -> QuantFn:
    return Program(obs(5) - LIFT_Z, "LiftedObj")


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


def _fixed_goal(point: np.ndarray, eps: float, label: str) -> QuantFn:
    d = [o - float(p) for o, p in zip(_coords(OBJECT), point, strict=True)]
    return Program(eps - norm(d), label)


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
        return _fixed_goal(np.asarray(arg, dtype=np.float64), GOAL_EPS, f"ObjAt({list(arg)})")
    name = str(arg)
    if name != RANDOM_GOAL:
        point = np.asarray(envdef.goals[name], dtype=np.float64)
        eps = float((getattr(envdef, "goal_eps", {}) or {}).get(name, GOAL_EPS))
        return _fixed_goal(point, eps, f"ObjAt({name})")
    d = [g - o for g, o in zip(_coords(GOAL), _coords(OBJECT), strict=True)]
    return Program(GOAL_EPS - norm([*d, _width() - HOLD_WIDTH]), "ObjAt(goal)")
