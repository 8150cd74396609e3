"""Bounds of a predicate program over a box of observations (interval arithmetic).

:func:`bounds` gives ``(lo, hi)`` with ``lo <= e(o) <= hi`` for every observation ``o`` in
the box ``low <= o <= high`` (infinite sides allowed). The bounds are sound, not always
tight (a coordinate read twice is treated as two independent ones, except in ``a * a``,
whose square is exact), so ``hi <= 0`` *proves* that no observation in the box satisfies
the predicate: what ``dirl check`` says about a region beyond the observation space or
inside a wall. Imports numpy only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from dirl_cli.predicates.program import Expr

__all__ = ["bounds"]


def _mul(a: tuple[float, float], b: tuple[float, float]) -> tuple[float, float]:
    prods = []
    for x in a:
        for y in b:
            prods.append(0.0 if x == 0.0 or y == 0.0 else x * y)  # 0 * inf is 0 here
    return min(prods), max(prods)


def _square(a: tuple[float, float]) -> tuple[float, float]:
    lo, hi = a
    if lo >= 0:
        return lo * lo, hi * hi
    if hi <= 0:
        return hi * hi, lo * lo
    return 0.0, max(lo * lo, hi * hi)


Interval = tuple[float, float]


def _add(a: Interval, b: Interval) -> Interval:
    return a[0] + b[0], a[1] + b[1]


def _sub(a: Interval, b: Interval) -> Interval:
    return a[0] - b[1], a[1] - b[0]


def _min(a: Interval, b: Interval) -> Interval:
    return min(a[0], b[0]), min(a[1], b[1])


def _max(a: Interval, b: Interval) -> Interval:
    return max(a[0], b[0]), max(a[1], b[1])


def _neg(a: Interval) -> Interval:
    return -a[1], -a[0]


def _abs(a: Interval) -> Interval:
    lo, hi = a
    if lo < 0 < hi:
        return 0.0, max(-lo, hi)
    return min(abs(lo), abs(hi)), max(abs(lo), abs(hi))


def _sqrt(a: Interval) -> Interval:
    return math.sqrt(max(a[0], 0.0)), math.sqrt(max(a[1], 0.0))


def _if_positive(cond: Interval, then: Interval, other: Interval) -> Interval:
    if cond[0] > 0:
        return then
    if cond[1] <= 0:
        return other
    return min(then[0], other[0]), max(then[1], other[1])


_OPERATIONS = {
    "add": _add,
    "sub": _sub,
    "mul": _mul,
    "min": _min,
    "max": _max,
    "neg": _neg,
    "abs": _abs,
    "sqrt": _sqrt,
    "if_positive": _if_positive,
}
"""Each operation's interval of its result from its arguments' intervals."""


def bounds(e: Expr, low: Sequence[float], high: Sequence[float]) -> tuple[float, float]:
    """``(lo, hi)`` of ``e`` over the box ``[low, high]`` of observations."""
    memo: dict[int, tuple[float, float]] = {}

    def interval(n: Expr) -> Interval:
        op = n.op
        if op == "obs":
            i = int(n.value)
            return float(low[i]), float(high[i])
        if op == "const":
            return float(n.value), float(n.value)
        if op == "mul" and n.args[0] is n.args[1]:
            return _square(go(n.args[0]))
        args = [go(a) for a in n.args]
        if op not in _OPERATIONS:
            raise ValueError(f"unknown operation `{op}`")
        return _OPERATIONS[op](*args)

    def go(n: Expr) -> Interval:
        k = id(n)
        if k in memo:
            return memo[k]
        out = interval(n)
        if math.isnan(out[0]) or math.isnan(out[1]):  # inf - inf: nothing is known
            out = (-math.inf, math.inf)
        memo[k] = out
        return out

    return go(e)
