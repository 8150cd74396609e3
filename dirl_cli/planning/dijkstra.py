"""DiRL's search (paper, Algorithm 1): Dijkstra over the abstract graph with lazily learned
edge costs c(e) = -log P(e; pi_e, eta_u).

The search knows nothing of learning: it asks ``edge_probability(edge, path_to_src)`` for an
edge only when the edge's source vertex is popped, and the caller trains the edge starting
from the states that ``path_to_src`` (the best path found so far to the source) reaches.
An edge estimated at 0 is unusable. The search stops at the first final vertex popped.
Ties are broken by vertex id, so a run is deterministic. No printing, no saving: an
optional ``events`` object is told what happens (SB3-style callbacks).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from dirl_cli.graph.abstract import AbstractGraph, Edge

EdgeProbability = Callable[[Edge, Sequence[Edge]], float]


class SearchEvents:
    """Override what you need; every method is a no-op by default."""

    def vertex_popped(
        self, u: int, cost: float, path: Sequence[Edge], queue: Sequence[int]
    ) -> None: ...

    def edge_started(self, edge: Edge, path: Sequence[Edge]) -> None: ...

    def edge_done(self, edge: Edge, probability: float) -> None: ...


@dataclass
class SearchResult:
    found: bool
    path: list[int]  # vertex ids u0 .. u_k (empty when not found)
    edges: list[Edge]  # edges of the path
    cost: float  # c(rho) = -sum log p
    probabilities: dict[str, float] = field(default_factory=dict)  # every edge trained
    processed: list[int] = field(default_factory=list)  # vertices in the order popped

    @property
    def lower_bound(self) -> float:
        """exp(-c(rho)): the paper's Theorem 3.2 lower bound on success (from estimates)."""
        return math.exp(-self.cost) if self.found else 0.0


def edge_cost(p: float) -> float:
    """-log p, infinite for p <= 0 (an unusable edge)."""
    if not 0.0 <= p <= 1.0 or math.isnan(p):
        raise ValueError(f"edge probability must be in [0, 1], got {p}")
    return math.inf if p <= 0.0 else -math.log(p)


def search(
    graph: AbstractGraph,
    edge_probability: EdgeProbability,
    events: SearchEvents | None = None,
    prefetch: Callable[[list[Edge], list[Edge]], None] | None = None,
) -> SearchResult:
    """Run Algorithm 1; returns the chosen path, or ``found=False`` when no final is reachable.

    ``prefetch(edges, path)``, if given, is told the edges out of a popped vertex that the
    search is about to ask for, in the order it will ask, before the first is asked (so a
    caller may start training them at once); the search itself does not change."""
    events = events or SearchEvents()
    dist: dict[int, float] = {graph.initial: 0.0}
    best: dict[int, list[Edge]] = {graph.initial: []}
    done: set[int] = set()
    heap: list[tuple[float, int]] = [(0.0, graph.initial)]
    probs: dict[str, float] = {}
    order: list[int] = []
    finals = set(graph.finals)
    while heap:
        d, u = heapq.heappop(heap)
        if u in done or d > dist.get(u, math.inf):
            continue
        done.add(u)
        order.append(u)
        path = best[u]
        events.vertex_popped(u, d, path, sorted(v for _, v in heap if v not in done))
        if u in finals:
            return SearchResult(
                True, [graph.initial, *[e.dst for e in path]], list(path), d, probs, order
            )
        todo = [e for e in graph.outgoing(u) if e.dst not in done]
        if prefetch is not None and todo:
            prefetch(todo, list(path))
        for e in todo:
            events.edge_started(e, path)
            p = float(edge_probability(e, path))
            probs[e.key] = p
            events.edge_done(e, p)
            c = d + edge_cost(p)
            if c < dist.get(e.dst, math.inf):
                dist[e.dst] = c
                best[e.dst] = [*path, e]
                heapq.heappush(heap, (c, e.dst))
    return SearchResult(False, [], [], math.inf, probs, order)
