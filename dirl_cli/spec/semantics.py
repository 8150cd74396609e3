"""Semantics of SPECTRL (paper, Section 2) on finite trajectories of predicate valuations.

A *trace* maps each atom of a specification to a numpy array over time (length t + 1 for a
trajectory s_0 .. s_t): Booleans for :func:`monitor`, floats for the quantitative value
of predicates (``&`` = min, ``|`` = max, ``!`` = minus; an atom holds iff its value > 0).

The monitor computes, for a set of start indices S, the set of end indices j such that
zeta_{i:j} satisfies phi for some i in S, by structural recursion (each case O(t), and
``ensuring`` splits S into the maximal runs where its predicate holds). It is exact for the
finite-trajectory semantics of the paper and independent of the abstract graph, so tests
can check one against the other.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from dirl_cli.spec.ast import (
    Achieve,
    And,
    Atom,
    Choice,
    Const,
    Ensuring,
    Not,
    Or,
    Pred,
    Seq,
    Spec,
)

Trace = Mapping[Atom, np.ndarray]


def _length(trace: Trace, default: int | None = None) -> int:
    for v in trace.values():
        return len(v)
    if default is None:
        raise ValueError("empty trace: pass length= for specifications without atoms")
    return default


def holds(pred: Pred, trace: Trace, length: int | None = None) -> np.ndarray:
    """Boolean value of a predicate at every index: a bool array."""
    if isinstance(pred, Atom):
        try:
            v = np.asarray(trace[pred])
        except KeyError:
            raise KeyError(f"the trace has no values for atom {pred}") from None
        return v > 0 if v.dtype != bool else v
    if isinstance(pred, Const):
        return np.full(_length(trace, length), pred.value, dtype=bool)
    if isinstance(pred, Not):
        return ~holds(pred.arg, trace, length)
    if isinstance(pred, And):
        return holds(pred.left, trace, length) & holds(pred.right, trace, length)
    if isinstance(pred, Or):
        return holds(pred.left, trace, length) | holds(pred.right, trace, length)
    raise TypeError(f"not a predicate: {pred!r}")


def quantitative(pred: Pred, values: Trace, length: int | None = None) -> np.ndarray:
    """Quantitative value of a predicate (paper, appendix "Shaped Rewards"): min/max/minus."""
    if isinstance(pred, Atom):
        return np.asarray(values[pred], dtype=np.float64)
    if isinstance(pred, Const):
        return np.full(_length(values, length), np.inf if pred.value else -np.inf)
    if isinstance(pred, Not):
        return -quantitative(pred.arg, values, length)
    if isinstance(pred, And):
        return np.minimum(
            quantitative(pred.left, values, length), quantitative(pred.right, values, length)
        )
    if isinstance(pred, Or):
        return np.maximum(
            quantitative(pred.left, values, length), quantitative(pred.right, values, length)
        )
    raise TypeError(f"not a predicate: {pred!r}")


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Maximal [lo, hi] index runs where ``mask`` holds."""
    padded = np.concatenate(([False], mask, [False]))
    d = np.diff(padded.astype(np.int8))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def ends(spec: Spec, starts: np.ndarray, trace: Trace, length: int | None = None) -> np.ndarray:
    """Bool array E with E[j] iff zeta_{i:j} |= spec for some i with starts[i]."""
    n = len(starts)
    if not starts.any():
        return np.zeros(n, dtype=bool)
    if isinstance(spec, Achieve):
        b = holds(spec.pred, trace, n)
        started = np.logical_or.accumulate(starts)  # some start i <= k
        return np.logical_or.accumulate(b & started)  # some k in [i, j] with b
    if isinstance(spec, Ensuring):
        b = holds(spec.pred, trace, n)
        out = np.zeros(n, dtype=bool)
        for lo, hi in _runs(b & np.logical_or.accumulate(starts)):
            s = np.zeros(n, dtype=bool)
            s[lo : hi + 1] = starts[lo : hi + 1]
            if s.any():
                e = ends(spec.spec, s, trace, n)
                out[lo : hi + 1] |= e[lo : hi + 1]
        return out
    if isinstance(spec, Seq):
        e1 = ends(spec.first, starts, trace, n)
        s2 = np.zeros(n, dtype=bool)
        s2[1:] = e1[:-1]  # the second part starts at the state after the first part's end
        return ends(spec.second, s2, trace, n)
    if isinstance(spec, Choice):
        return ends(spec.left, starts, trace, n) | ends(spec.right, starts, trace, n)
    raise TypeError(f"not a specification: {spec!r}")


def monitor(spec: Spec, trace: Trace, length: int | None = None) -> np.ndarray:
    """E[t] iff the prefix zeta_{0:t} satisfies ``spec`` (finite semantics), for every t."""
    n = _length(trace, length)
    starts = np.zeros(n, dtype=bool)
    if n:
        starts[0] = True
    return ends(spec, starts, trace, n)


def satisfies(spec: Spec, trace: Trace, length: int | None = None) -> bool:
    """zeta_{0:t} |= spec for the whole finite trajectory (t = last index)."""
    e = monitor(spec, trace, length)
    return bool(e[-1]) if len(e) else False


def satisfied_by_prefix(spec: Spec, trace: Trace, length: int | None = None) -> bool:
    """Some prefix satisfies ``spec``: how an (infinite) rollout is judged (paper, Sec. 2)."""
    return bool(monitor(spec, trace, length).any())
