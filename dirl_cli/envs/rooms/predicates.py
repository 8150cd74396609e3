"""Atomic predicates of the rooms world: ``reach(row, col)`` and ``avoid(row, col)``.

Both talk about the 2 x 2 centre box of a room (paper, appendix "Case Study: Rooms
Environment"; :meth:`dirl_cli.envs.defs.RoomsEnvDef.centre_box`).

``reach``'s quantitative value at a point s, with ``m_i = min(s_i - low_i, high_i - s_i)``
the signed margin along axis i, is

* inside the box: the L-infinity margin ``min(m_0, m_1)`` (in (0, 1]), as the original;
* elsewhere: minus the L1 distance to the box, ``min(m_0, 0) + min(m_1, 0)``.

It is continuous, and positive exactly in the *open* box: points on the box's boundary
have value 0, so they do not reach it. Outside, the L1 distance keeps both axes' errors in
the reward (measured: docs/benchmarks.md, "Reach shaping").

``avoid`` is minus ``reach`` (the original's avoid was positive everywhere, a bug): it
holds exactly outside the *closed* box, so touching the box's boundary counts as hitting
the obstacle.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from dirl_cli.predicates import INT, PredicateRegistry, QuantFn
from dirl_cli.predicates.program import Program, box_margin

REGISTRY = PredicateRegistry("rooms")

_ZERO = np.array(0.0)

_ROOM = (("row", INT), ("col", INT))


class CentreBoxValue(Program):
    """The quantitative value of ``reach`` (or, with ``sign=-1``, ``avoid``) of one box.

    The program :func:`~dirl_cli.predicates.program.box_margin` over ``obs[0], obs[1]``.
    Called on observations of shape (n, 2) (or (2,)), returns shape (n,) (or ()).
    """

    def __init__(
        self, low: Sequence[float], high: Sequence[float], sign: float = 1.0, label: str = ""
    ):
        self.low = (float(low[0]), float(low[1]))
        self.high = (float(high[0]), float(high[1]))
        self.sign = float(sign)
        value = box_margin((0, 1), self.low, self.high)
        super().__init__(value if self.sign > 0 else -value, label)
        self._low, self._high = np.array(self.low), np.array(self.high)

    def __call__(self, o: np.ndarray) -> np.ndarray:
        """The program's value, both axes' margins in one numpy call each: the same
        operations on each number as the compiled program, so the same bits, in fewer
        calls (docs/benchmarks.md, "Rooms: CPU per env step")."""
        s = np.asarray(o, dtype=np.float64)[..., :2]
        m = np.minimum(s - self._low, self._high - s)
        inner = np.minimum(m[..., 0], m[..., 1])
        out = np.minimum(m, _ZERO)  # a 0-d zero: the same numbers as 0.0, faster
        out = out[..., 0] + out[..., 1]
        if not isinstance(out, np.ndarray):  # one point: a numpy scalar
            out = np.where(inner > 0.0, inner, out)
            return out if self.sign > 0 else -out
        # inside (inner > 0) the L-inf margin, else the L1 distance: np.where's choice,
        # written into the fresh sum
        np.copyto(out, inner, where=inner > _ZERO)
        return out if self.sign > 0 else np.negative(out, out=out)

    def __repr__(self) -> str:
        (l0, l1), (h0, h1) = self.low, self.high
        return f"<{self.label or 'box'} [{l0:g}, {h0:g}] x [{l1:g}, {h1:g}]>"


def validate_room(args: tuple[Any, ...], envdef: Any) -> str | None:
    """Why ``(row, col)`` is not a room of ``envdef``'s grid, or None."""
    row, col = args
    for name, x in (("row", row), ("col", col)):
        if isinstance(x, bool) or not isinstance(x, int | np.integer):
            return f"`{name}` must be an integer, got `{x}`"
    grid = getattr(envdef, "grid", None)
    if grid is None:
        return None
    rows, cols = (int(x) for x in grid)
    if not (0 <= row < rows and 0 <= col < cols):
        return f"room ({row}, {col}) is outside the {rows} x {cols} grid"
    return None


def _bind(name: str, sign: float, args: tuple[Any, ...], envdef: Any) -> QuantFn:
    why = validate_room(args, envdef)
    if why is not None:
        raise ValueError(f"{name}{tuple(args)}: {why}")
    low, high = envdef.centre_box(args)
    return CentreBoxValue(low, high, sign, f"{name}({args[0]}, {args[1]})")


@REGISTRY.register(
    "reach",
    _ROOM,
    doc="Be strictly inside the 2 x 2 centre box of room (row, col); value: the L-inf margin"
    " inside the box, minus the L1 distance to it outside.",
    validate=validate_room,
)
def reach(args: tuple[Any, ...], envdef: Any) -> QuantFn:
    """Bind ``reach(row, col)``."""
    return _bind("reach", 1.0, args, envdef)


@REGISTRY.register(
    "avoid",
    _ROOM,
    doc="Be outside the closed 2 x 2 centre box of room (row, col); value: minus reach's.",
    validate=validate_room,
)
def avoid(args: tuple[Any, ...], envdef: Any) -> QuantFn:
    """Bind ``avoid(row, col)``."""
    return _bind("avoid", -1.0, args, envdef)
