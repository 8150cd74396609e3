"""AST -> abstract graph, inductively, exactly as the paper's appendix A constructs it.

* ``achieve b``: u0 -> u_b, beta(u_b) = S_b, Z_safe = Z_term = all trajectories.
* ``phi ensuring b``: same graph; every non-initial region, safe set and terminal set is
  intersected with b.
* ``phi1 ; phi2``: the union without phi2's initial vertex, plus edges from every final
  vertex of phi1 to every successor of phi2's initial vertex, with safe set
  Z_term(u1) o Z_safe(u0^2 -> u2).
* ``phi1 or phi2``: the union with the two initial vertices merged.

Vertices are renumbered at the end: the initial vertex is 0, then a topological order with
ties broken by construction order, so output is stable.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from dirl_cli.graph.abstract import AbstractGraph, Always, Edge, Safety, Then, Vertex
from dirl_cli.spec.ast import TRUE, Achieve, Choice, Ensuring, Pred, Seq, Spec, conj


@dataclass
class _G:
    """Mutable graph under construction (internal)."""

    regions: dict[int, Pred] = field(default_factory=dict)
    edges: dict[tuple[int, int], Safety] = field(default_factory=dict)
    initial: int = -1
    finals: dict[int, Pred] = field(default_factory=dict)  # final -> terminal predicate


class _Builder:
    def __init__(self) -> None:
        self.next_id = 0

    def fresh(self) -> int:
        self.next_id += 1
        return self.next_id - 1

    def build(self, spec: Spec) -> _G:
        if isinstance(spec, Achieve):
            g = _G()
            g.initial = self.fresh()
            u = self.fresh()
            g.regions = {g.initial: TRUE, u: spec.pred}
            g.edges = {(g.initial, u): Always(TRUE)}
            g.finals = {u: TRUE}
            return g
        if isinstance(spec, Ensuring):
            g = self.build(spec.spec)
            b = spec.pred
            g.regions = {u: (r if u == g.initial else conj(r, b)) for u, r in g.regions.items()}
            g.edges = {k: _restrict(s, b) for k, s in g.edges.items()}
            g.finals = {u: conj(t, b) for u, t in g.finals.items()}
            return g
        if isinstance(spec, Seq):
            g1, g2 = self.build(spec.first), self.build(spec.second)
            g = _G(initial=g1.initial)
            g.regions = {**g1.regions, **{u: r for u, r in g2.regions.items() if u != g2.initial}}
            g.edges = dict(g1.edges)
            g.edges.update({k: s for k, s in g2.edges.items() if k[0] != g2.initial})
            for u1, term in g1.finals.items():
                for (src, u2), s2 in g2.edges.items():
                    if src == g2.initial:
                        assert isinstance(s2, Always)  # invariant: edges out of u0 are Z_b
                        g.edges[(u1, u2)] = Then(term, s2.pred)
            g.finals = dict(g2.finals)
            return g
        if isinstance(spec, Choice):
            g1, g2 = self.build(spec.left), self.build(spec.right)
            g = _G(initial=self.fresh())
            g.regions = {g.initial: TRUE}
            for gi in (g1, g2):
                g.regions.update({u: r for u, r in gi.regions.items() if u != gi.initial})
                for (src, dst), s in gi.edges.items():
                    g.edges[(g.initial if src == gi.initial else src, dst)] = s
                g.finals.update(gi.finals)
            return g
        raise TypeError(f"not a specification: {spec!r}")


def _restrict(s: Safety, b: Pred) -> Safety:
    """Z ∩ Z_b for both forms of safe set."""
    if isinstance(s, Always):
        return Always(conj(s.pred, b))
    return Then(conj(s.first, b), conj(s.second, b))


def _topological(g: _G) -> list[int]:
    succ: dict[int, list[int]] = {u: [] for u in g.regions}
    indeg = {u: 0 for u in g.regions}
    for src, dst in g.edges:
        succ[src].append(dst)
        indeg[dst] += 1
    order: list[int] = []
    ready = sorted(u for u, d in indeg.items() if d == 0)
    # the initial vertex first (it is the only source: every other vertex has an in-edge)
    ready.sort(key=lambda u: (u != g.initial, u))
    while ready:
        u = ready.pop(0)
        order.append(u)
        for v in sorted(succ[u]):
            indeg[v] -= 1
            if indeg[v] == 0:
                ready.append(v)
        ready.sort(key=lambda u: (u != g.initial, u))
    if len(order) != len(g.regions):  # pragma: no cover - the construction yields a DAG
        raise AssertionError("abstract graph has a cycle")
    return order


def build_graph(spec: Spec) -> AbstractGraph:
    """The abstract graph G_phi and terminal sets of a specification (paper, appendix A)."""
    g = _Builder().build(spec)
    order = _topological(g)
    new = {old: i for i, old in enumerate(order)}
    vertices = tuple(Vertex(new[u], g.regions[u]) for u in order)
    edges = tuple(
        sorted(
            (Edge(new[s], new[d], safety) for (s, d), safety in g.edges.items()),
            key=lambda e: (e.src, e.dst),
        )
    )
    finals = tuple(sorted(new[u] for u in g.finals))
    terminal = tuple(sorted((new[u], t) for u, t in g.finals.items()))
    return AbstractGraph(vertices, edges, new[g.initial], finals, terminal)
