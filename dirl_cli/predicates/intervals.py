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


def bounds(e: Expr, low: Sequence[float], high: Sequence[float]) -> tuple[float, float]:
    """``(lo, hi)`` of ``e`` over the box ``[low, high]`` of observations."""
    memo: dict[int, tuple[float, float]] = {}

    def go(n: Expr) -> tuple[float, float]:
        k = id(n)
        if k in memo:
            return memo[k]
        op = n.op
        if op == "obs":
            i = int(n.value)
            out = (float(low[i]), float(high[i]))
        elif op == "const":
            out = (float(n.value), float(n.value))
        elif op == "mul" and n.args[0] is n.args[1]:
            out = _square(go(n.args[0]))
        else:
            args = [go(a) for a in n.args]
            if op == "add":
                (a, b), (c, d) = args
                out = (a + c, b + d)
            elif op == "sub":
                (a, b), (c, d) = args
                out = (a - d, b - c)
            elif op == "mul":
                out = _mul(args[0], args[1])
            elif op == "min":
                (a, b), (c, d) = args
                out = (min(a, c), min(b, d))
            elif op == "max":
                (a, b), (c, d) = args
                out = (max(a, c), max(b, d))
            elif op == "neg":
                (a, b), = args
                out = (-b, -a)
            elif op == "abs":
                (a, b), = args
                out = (0.0, max(-a, b)) if a < 0 < b else (min(abs(a), abs(b)), max(abs(a), abs(b)))
            elif op == "sqrt":
                (a, b), = args
                out = (math.sqrt(max(a, 0.0)), math.sqrt(max(b, 0.0)))
            elif op == "if_positive":
                (c, d), then, other = args
                if c > 0:
                    out = then
                elif d <= 0:
                    out = other
                else:
                    out = (min(then[0], other[0]), max(then[1], other[1]))
            else:
                raise ValueError(f"unknown operation `{op}`")
        if math.isnan(out[0]) or math.isnan(out[1]):  # inf - inf: nothing is known
            out = (-math.inf, math.inf)
        memo[k] = out
        return out

    return go(e)
