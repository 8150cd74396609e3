"""When a finite trajectory satisfies (G, Z_term) (paper, appendix A, definition).

A dynamic programme over (vertex, index): ``reach[u][i]`` says some path u0 -> ... -> u and
indices 0 = i_0 <= i_1 < ... < i_k = i meet the region and safe-set conditions. Edges out
of the initial vertex may take zero steps (i_0 <= i_1); every later edge needs at least
one. O(|E| t^2): meant for tests and diagnostics, not for hot loops.
"""

from __future__ import annotations

import numpy as np

from dirl_cli.graph.abstract import AbstractGraph, Always, Safety
from dirl_cli.spec.semantics import Trace, holds


def _all_on(mask: np.ndarray) -> np.ndarray:
    """A[i, j] (i <= j): mask holds on every index of [i, j]."""
    n = len(mask)
    a = np.zeros((n, n), dtype=bool)
    for i in range(n):
        run = np.logical_and.accumulate(mask[i:])
        a[i, i:] = run
    return a


def _safe_matrix(s: Safety, trace: Trace, n: int) -> np.ndarray:
    """Z[i, j]: the sub-trajectory zeta_{i:j} is in the safe set."""
    if isinstance(s, Always):
        return _all_on(holds(s.pred, trace, n))
    a1 = _all_on(holds(s.first, trace, n))
    a2 = _all_on(holds(s.second, trace, n))
    z = np.zeros((n, n), dtype=bool)
    for i in range(n):
        for j in range(i + 1, n):
            # exists m in [i, j-1]: b1 on [i, m] and b2 on [m+1, j]
            z[i, j] = bool(np.any(a1[i, i:j] & a2[i + 1 : j + 1, j]))
    return z


def graph_satisfied(graph: AbstractGraph, trace: Trace, length: int | None = None) -> bool:
    """zeta |= (G, Z_term) for the whole finite trajectory in ``trace``."""
    n = length if length is not None else len(next(iter(trace.values())))
    reach = {v.id: np.zeros(n, dtype=bool) for v in graph.vertices}
    reach[graph.initial][0] = True
    in_region = {v.id: holds(v.region, trace, n) for v in graph.vertices}
    safe = {e.key: _safe_matrix(e.safety, trace, n) for e in graph.edges}
    for u in graph.topological():
        if not reach[u].any():
            continue
        for e in graph.outgoing(u):
            z = safe[e.key]
            for i in np.flatnonzero(reach[u]):
                lo = i if u == graph.initial else i + 1
                ok = z[i, lo:] & in_region[e.dst][lo:]
                reach[e.dst][lo:] |= ok
    for u, term in graph.terminal:
        t_ok = _all_on(holds(term, trace, n))[:, n - 1]
        if np.any(reach[u] & t_ok):
            return True
    return False
