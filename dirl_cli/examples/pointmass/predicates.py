"""Atomic predicates of the point mass (:class:`dirl_cli.examples.pointmass.PointMassEnv`).

* ``near(x, y)``: the mass is within ``NEAR_RADIUS`` of the point ``(x, y)``; value
  ``NEAR_RADIUS - ||p - (x, y)||``.
* ``away(x, y, r)``: the mass is farther than ``r`` from ``(x, y)``; value
  ``||p - (x, y)|| - r``.
* ``slow``: the speed is below ``SLOW_SPEED``; value ``SLOW_SPEED - ||v||``.

Each value is positive exactly when the predicate holds (dirl's sign rule). The bound
functions also describe themselves as primitive programs (``primitive()``), which is
what lets ``dirl export --format torchscript`` compile them into the exported module.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dirl_cli.predicates import NUMBER, PredicateRegistry

REGISTRY = PredicateRegistry("pointmass")
OBSERVATION = ["x", "y", "vx", "vy"]  # names of the observation's coordinates

NEAR_RADIUS = 0.5
SLOW_SPEED = 0.2


class Distance:
    """``sign * (radius - ||obs[dims] - centre||)`` on observations (n, 4) -> (n,)."""

    def __init__(
        self, dims: tuple[int, int], centre: tuple[float, float], radius: float, sign: float
    ):
        self.dims = list(dims)
        self.centre = np.asarray(centre, dtype=np.float64)
        self.radius = float(radius)
        self.sign = float(sign)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        d = np.asarray(obs, dtype=np.float64)[..., self.dims] - self.centre
        return self.sign * (self.radius - np.sqrt(np.sum(d * d, axis=-1)))

    def primitive(self) -> dict[str, Any]:
        ball = {"ball": {"dims": self.dims, "center": self.centre.tolist(), "radius": self.radius}}
        return ball if self.sign > 0 else {"neg": ball}


def _positive_radius(args: tuple[Any, ...], envdef: Any) -> str | None:
    return None if args[2] > 0 else f"the radius must be positive, got {args[2]}"


@REGISTRY.register(
    "near", [("x", NUMBER), ("y", NUMBER)], doc=f"within {NEAR_RADIUS} of the point (x, y)"
)
def near(args: tuple[Any, ...], envdef: Any) -> Distance:
    return Distance((0, 1), (float(args[0]), float(args[1])), NEAR_RADIUS, 1.0)


@REGISTRY.register(
    "away",
    [("x", NUMBER), ("y", NUMBER), ("r", NUMBER)],
    doc="farther than r from the point (x, y)",
    validate=_positive_radius,
)
def away(args: tuple[Any, ...], envdef: Any) -> Distance:
    return Distance((0, 1), (float(args[0]), float(args[1])), float(args[2]), -1.0)


@REGISTRY.register("slow", doc=f"speed below {SLOW_SPEED}")
def slow(args: tuple[Any, ...], envdef: Any) -> Distance:
    return Distance((2, 3), (0.0, 0.0), SLOW_SPEED, 1.0)
