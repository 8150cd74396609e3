"""TLTL's reward: the quantitative semantics (robustness) of a spec over whole rollouts.

The robustness of an interval [i, j] of a finite trajectory (as the reference code's
``quantitative_semantics_dp`` computes it):

* rho(achieve b, [i,j])     = max_{i<=t<=j} b(s_t)
* rho(phi ensuring b, [i,j]) = min(rho(phi, [i,j]), min_{i<=t<=j} b(s_t))
* rho(phi1 ; phi2, [i,j])    = max_{i<=k<j} min(rho(phi1, [i,k]), rho(phi2, [k+1,j]))
* rho(phi1 or phi2, [i,j])   = max(rho(phi1, [i,j]), rho(phi2, [i,j]))

The reference fills the whole (i, j) table, O(L^3) per rollout in Python. Here the
recursion runs forward from weighted starts, as ``semantics.ends`` does for the Boolean
monitor: F(phi, S, c)[j] = max_i min(S_i, rho_c(phi, [i, j])), with c a pointwise
constraint (the min of the enclosing ``ensuring`` predicates, which hold on every state of
an interval and so split over ``;``). Then

* F(phi1 ; phi2, S, c) = F(phi2, shift(F(phi1, S, c)), c)   (shift: index k -> k + 1)
* F(phi1 or phi2, S, c) = max of both;  F(phi ensuring b, S, c) = F(phi, S, min(c, b))
* F(achieve b, S, c): a scan over j of X_j = min(c_j, max(X_{j-1}, S_j)) (a start, the
  constraint kept since) and Y_j = min(c_j, max(Y_{j-1}, min(b_j, max(X_{j-1}, S_j)))).

With S = (+inf, -inf, ..., -inf), F[j] is rho(phi, [0, j]) for every prefix at once: O(L)
per rollout and operator, vectorised over the batch.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from dirl_cli.spec.ast import Achieve, Choice, Ensuring, Pred, Seq, Spec

INF = np.inf


def _achieve(b: np.ndarray, s: np.ndarray, c: np.ndarray | None) -> np.ndarray:
    if c is None:  # no constraint: two running maxima
        return np.maximum.accumulate(np.minimum(b, np.maximum.accumulate(s, axis=1)), axis=1)
    n, L = b.shape
    out = np.empty((n, L))
    x = np.full(n, -INF)
    y = np.full(n, -INF)
    for j in range(L):
        started = np.maximum(x, s[:, j])
        y = np.minimum(c[:, j], np.maximum(y, np.minimum(b[:, j], started)))
        x = np.minimum(c[:, j], started)
        out[:, j] = y
    return out


def _forward(spec: Spec, s: np.ndarray, c: np.ndarray | None, val) -> np.ndarray:
    if isinstance(spec, Achieve):
        return _achieve(val(spec.pred), s, c)
    if isinstance(spec, Ensuring):
        b = val(spec.pred)
        return _forward(spec.spec, s, b if c is None else np.minimum(c, b), val)
    if isinstance(spec, Seq):
        f1 = _forward(spec.first, s, c, val)
        s2 = np.full_like(f1, -INF)
        s2[:, 1:] = f1[:, :-1]
        return _forward(spec.second, s2, c, val)
    if isinstance(spec, Choice):
        return np.maximum(_forward(spec.left, s, c, val), _forward(spec.right, s, c, val))
    raise TypeError(f"not a specification: {spec!r}")


def prefix_robustness(spec: Spec, values: Callable[[Pred], np.ndarray], n: int, L: int):
    """R (n, L): R[r, j] = rho(spec, [0, j]) on rollout r. ``values(pred)`` gives the
    predicate's quantitative values (n, L) (each called once per occurrence)."""
    cache: dict[Pred, np.ndarray] = {}

    def val(p: Pred) -> np.ndarray:
        if p not in cache:
            cache[p] = np.asarray(values(p), dtype=np.float64).reshape(n, L)
        return cache[p]

    s = np.full((n, L), -INF)
    s[:, 0] = INF
    return _forward(spec, s, None, val)


def robustness(spec: Spec, values: Callable[[Pred], np.ndarray], n: int, L: int) -> np.ndarray:
    """rho(spec, [0, L-1]) (n,): the robustness of each whole rollout."""
    return prefix_robustness(spec, values, n, L)[:, -1]


def trajectory_robustness(
    spec: Spec, pred_fn: Callable[[Pred], Callable], traj: np.ndarray
) -> np.ndarray:
    """Robustness (n,) of whole trajectories (n, L, d); ``pred_fn(pred)`` is a vectorised
    quantitative function of observations (``Bound.pred_fn``)."""
    n, L, d = traj.shape
    flat = traj.reshape(n * L, d)
    return robustness(spec, lambda p: pred_fn(p)(flat), n, L)
