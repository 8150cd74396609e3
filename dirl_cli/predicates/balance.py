"""Atoms in different units, put in one scale for an edge's reward.

A target like Reacher's ``near(0.05) & slow(1.0)`` mixes metres (``near``'s value spans
about 0.4 under random actions) with radians per second (``slow``'s spans 36-45): the min
of the ``&`` is the speed's nearly everywhere, so the reward says little about the distance
and the edge does not learn. Where the spans of a predicate's atoms differ by
:data:`MIXED_SCALES` or more, each atom's value is multiplied by ``k = least span / its
span`` in the reward (:func:`balanced`), so every atom moves about as far as the narrowest.

Scaling an atom by ``k > 0`` keeps the sign of every and/or/not above it (min, max and
minus commute with a positive factor's sign), so the balanced value is positive exactly
where the predicate holds, and its size is never above the predicate's (``|g| <= |f|``
for factors at most 1): success is still judged by the predicate itself.
"""

from __future__ import annotations

from typing import Any

from dirl_cli.predicates import QuantFn
from dirl_cli.spec.ast import And, Atom, Const, Not, Or, Pred, atoms

MIXED_SCALES = 3.0
"""Atoms whose value spans (under random actions) differ by this factor or more are put in
one scale. Measured with defaults at seed 0 (docs/benchmarks.md, "Atoms in one scale"):
Reacher's `near(0.05) & slow(2.0)` (spans 0.39 and 36-47) 0.229 before, 0.992 after;
Pendulum's `up(0.95) & slow(0.5)` (spans 2.0 and 8.0: the speed's min rewards holding
still at the bottom) failed before (0.31 estimated), 0.988 after. Atoms in one unit span
alike (the point mass's `near` and `away`: 9.4 and 9.1) and keep their reward."""


NEGLIGIBLE_SPAN = 1e-6
"""A span below this fraction of the widest is taken as no span (random actions only
jittered the atom's coordinate): it would set every other atom's scale near 0."""


def may_balance(pred: Pred) -> bool:
    """Whether ``pred`` has an and/or over two atoms or more (whose units may differ)."""
    if len(set(atoms(pred))) < 2:
        return False
    stack = [pred]
    while stack:
        p = stack.pop()
        if isinstance(p, And | Or):
            return True
        if isinstance(p, Not):
            stack.append(p.arg)
    return False


def factors(pred: Pred, spans: dict[Atom, float]) -> dict[Atom, float] | None:
    """Each atom's factor (least positive span / its span) where ``pred``'s atoms' spans
    differ by :data:`MIXED_SCALES` or more; None where they do not (the reward is the
    predicate's own value). An atom of span 0 (or none measured, or one below
    :data:`NEGLIGIBLE_SPAN` of the widest) keeps factor 1."""
    if not may_balance(pred):
        return None
    measured = {a: spans.get(a, 0.0) for a in set(atoms(pred))}
    widest = max(measured.values(), default=0.0)
    wide = {a: v for a, v in measured.items() if v > NEGLIGIBLE_SPAN * widest and v > 0.0}
    if len(wide) < 2:
        return None
    least = min(wide.values())
    if max(wide.values()) < MIXED_SCALES * least:
        return None
    return {a: least / s for a, s in wide.items()}


def balanced(pred: Pred, fns: dict[Atom, QuantFn], scale: dict[Atom, float]) -> QuantFn:
    """``pred``'s quantitative function with each atom ``a`` of ``scale`` multiplied by
    ``scale[a]`` (:func:`~dirl_cli.predicates.bind.compile_pred`'s rules otherwise)."""
    from dirl_cli.predicates.bind import compile_pred

    return compile_pred(pred, {**fns, **{a: _times(fns[a], k) for a, k in scale.items()}})


def balanced_interval(
    pred: Pred, interval: dict[Atom, tuple[float, float]], scale: dict[Atom, float]
) -> tuple[float, float]:
    """``(lo, hi)`` of :func:`balanced`'s value where each atom ``a``'s own value lies in
    ``interval[a]`` (min and max are monotone, minus swaps the ends; ``true``/``false``
    are +-inf)."""
    if isinstance(pred, Atom):
        lo, hi = interval[pred]
        k = scale.get(pred, 1.0)
        return lo * k, hi * k
    if isinstance(pred, Const):
        v = float("inf") if pred.value else float("-inf")
        return v, v
    if isinstance(pred, Not):
        lo, hi = balanced_interval(pred.arg, interval, scale)
        return -hi, -lo
    if isinstance(pred, And | Or):
        (a, b), (c, d) = (balanced_interval(p, interval, scale) for p in (pred.left, pred.right))
        return (min(a, c), min(b, d)) if isinstance(pred, And) else (max(a, c), max(b, d))
    raise TypeError(f"not a predicate: {pred!r}")


def _times(fn: QuantFn, k: float) -> QuantFn:
    def scaled(obs: Any):
        return fn(obs) * k

    return scaled
