"""The abstract graph as immutable data. Behaviour (training, search) lives elsewhere.

Vertices carry their subgoal region as a predicate (the initial vertex's region is
``true``, i.e. all of S). Safe-trajectory sets take the two forms of the paper's appendix
"Shaped Rewards": ``Always(b)`` (Z_b: every state satisfies b) and ``Then(b1, b2)``
(Z_b1 o Z_b2: b1 on a prefix, then b2 on the rest, which is non-empty). Final vertices
carry their terminal set, always of the form Z_b (appendix A's stronger invariant).
"""

from __future__ import annotations

from dataclasses import dataclass

from dirl_cli.spec.ast import Pred
from dirl_cli.spec.printer import to_text


@dataclass(frozen=True)
class Always:
    """Z_b: every state of the sub-trajectory satisfies ``pred``."""

    pred: Pred

    def text(self) -> str:
        return to_text(self.pred)


@dataclass(frozen=True)
class Then:
    """Z_b1 o Z_b2: ``first`` holds on a prefix, ``second`` on the (non-empty) rest."""

    first: Pred
    second: Pred

    def text(self) -> str:
        return f"{to_text(self.first)} then {to_text(self.second)}"


Safety = Always | Then


@dataclass(frozen=True)
class Vertex:
    id: int
    region: Pred  # beta(u) = S_region; ``true`` for the initial vertex
    leg_of: str = ""  # a waypoint of the spec's edge of this key (graph/legs.py); "" otherwise


@dataclass(frozen=True)
class Edge:
    src: int
    dst: int
    safety: Safety

    @property
    def key(self) -> str:
        """A stable name for files and logs: ``"src-dst"`` (there are no parallel edges)."""
        return f"{self.src}-{self.dst}"


@dataclass(frozen=True)
class AbstractGraph:
    """G = (U, E, u0, F, beta, Z_safe) plus the terminal sets Z_term of final vertices."""

    vertices: tuple[Vertex, ...]  # indexed by id: vertices[i].id == i
    edges: tuple[Edge, ...]  # sorted by (src, dst)
    initial: int
    finals: tuple[int, ...]  # sorted
    terminal: tuple[tuple[int, Pred], ...]  # (final vertex, b) with Z_term = Z_b

    def region(self, u: int) -> Pred:
        return self.vertices[u].region

    def target(self, e: Edge) -> Pred:
        return self.vertices[e.dst].region

    def topological(self) -> list[int]:
        """Vertex ids in topological order, the smallest id first among those ready: the ids
        themselves in a spec's graph (:mod:`dirl_cli.graph.build` numbers them so); in a
        graph with legs (:mod:`dirl_cli.graph.legs`, waypoints numbered after the spec's
        vertices) each waypoint comes after its leg's source and before its successors."""
        import heapq

        indegree = {v.id: 0 for v in self.vertices}
        for e in self.edges:
            indegree[e.dst] += 1
        ready = [u for u, d in indegree.items() if d == 0]
        heapq.heapify(ready)
        out = []
        while ready:
            u = heapq.heappop(ready)
            out.append(u)
            for e in self.outgoing(u):
                indegree[e.dst] -= 1
                if indegree[e.dst] == 0:
                    heapq.heappush(ready, e.dst)
        return out

    def outgoing(self, u: int) -> tuple[Edge, ...]:
        return tuple(e for e in self.edges if e.src == u)

    def edge(self, src: int, dst: int) -> Edge:
        for e in self.edges:
            if e.src == src and e.dst == dst:
                return e
        raise KeyError(f"no edge {src} -> {dst}")

    @staticmethod
    def _vertex_json(v: Vertex) -> dict:
        out = {"id": v.id, "region": to_text(v.region)}
        if v.leg_of:  # a waypoint vertex (graph/legs.py)
            out["leg_of"] = v.leg_of
        return out

    def to_json(self) -> dict:
        """``{"vertices", "initial", "finals", "edges": [{"src","dst","target","safety"}]}``."""
        return {
            "vertices": [self._vertex_json(v) for v in self.vertices],
            "initial": self.initial,
            "finals": list(self.finals),
            "edges": [
                {
                    "src": e.src,
                    "dst": e.dst,
                    "target": to_text(self.target(e)),
                    "safety": e.safety.text(),
                    "safety_kind": "always" if isinstance(e.safety, Always) else "then",
                }
                for e in self.edges
            ],
            "terminal": {str(u): to_text(b) for u, b in self.terminal},
        }
