"""An edge of the abstract graph split into legs through waypoint vertices.

An edge ``u -> v`` with safety ``Always(b)`` whose route is longer than one edge can learn
becomes ``u -> w1 -> ... -> wk -> v``: each ``wi`` a new vertex (ids after the spec's, so
every other vertex and edge keeps its id and key) whose region is a waypoint, each leg with
the edge's own safety ``Always(b)``. A trajectory that satisfies the legs in turn (stays in
``b`` on every leg, reaches each waypoint, then ``v``'s region) stays in ``b`` throughout and
ends in ``v``'s region: it satisfies the edge, so every path of the split graph is a path
of the spec's graph and the spec's semantics are unchanged. An edge of ``Then(b1, b2)`` (b1
on a prefix, then b2 on the non-empty rest) keeps it on its last leg and has ``Always(b1)``
on the others: b1 on the legs before, then the last leg's b1 prefix and b2 rest, is again
b1 on a prefix and b2 on the rest.

Each waypoint vertex records the key of the edge it splits (:attr:`Vertex.leg_of`), so a
saved graph says which of its edges are legs and :func:`without_legs` gives back the spec's
graph from it.
"""

from __future__ import annotations

from dirl_cli.graph.abstract import AbstractGraph, Always, Edge, Vertex
from dirl_cli.spec.ast import Pred
from dirl_cli.spec.printer import to_text


def split_edges(graph: AbstractGraph, plans: list[tuple[Edge, list[Pred]]]) -> AbstractGraph:
    """``graph`` with each edge of ``plans`` replaced by legs through its waypoints (in order)."""
    if not plans:
        return graph
    split = {e.key for e, _ in plans}
    vertices = list(graph.vertices)
    edges = [e for e in graph.edges if e.key not in split]
    for edge, regions in plans:
        if graph.edge(edge.src, edge.dst) != edge:
            raise ValueError(f"edge {edge.key} is not an edge of the graph")
        before = edge.safety if isinstance(edge.safety, Always) else Always(edge.safety.first)
        prev = edge.src
        for region in regions:
            w = Vertex(len(vertices), region, leg_of=edge.key)
            vertices.append(w)
            edges.append(Edge(prev, w.id, before))
            prev = w.id
        edges.append(Edge(prev, edge.dst, edge.safety))
    return AbstractGraph(
        tuple(vertices),
        tuple(sorted(edges, key=lambda e: (e.src, e.dst))),
        graph.initial,
        graph.finals,
        graph.terminal,
    )


def legs(graph: AbstractGraph) -> dict[str, list[int]]:
    """Spec edge key -> its waypoint vertices in order (empty: no edge is split)."""
    out: dict[str, list[int]] = {}
    for v in graph.vertices:
        if v.leg_of:
            out.setdefault(v.leg_of, []).append(v.id)
    return out


def describe(graph: AbstractGraph) -> list[str]:
    """One line per split edge: the edge, its waypoints and its legs."""
    out = []
    for key, ws in legs(graph).items():
        src, dst = key.split("-")
        target = to_text(graph.region(int(dst)))
        way = ", ".join(f"u{w} `{to_text(graph.region(w))}`" for w in ws)
        chain = " -> ".join(f"u{u}" for u in [int(src), *ws, int(dst)])
        out.append(f"edge u{src} -> u{dst} `{target}` is split into {len(ws) + 1} legs through "
                   f"{way} ({chain}; each leg an edge of its own, its safety kept)")  # fmt: skip
    return out


def without_legs(data: dict) -> dict:
    """The spec's graph (as :meth:`AbstractGraph.to_json` writes it) from a saved graph whose
    edges may be split into legs: the waypoint vertices dropped and each split edge put back
    (its safety: its legs'). A graph without legs comes back unchanged."""
    try:
        return _without_legs(data)
    except (KeyError, TypeError, ValueError, AttributeError):
        return data  # not a graph this dirl wrote: it matches no task's graph


def _without_legs(data: dict) -> dict:
    verts = data.get("vertices") or []
    if not isinstance(verts, list) or not any(
        isinstance(v, dict) and v.get("leg_of") for v in verts
    ):
        return data
    way = {v.get("id") for v in verts if isinstance(v, dict) and v.get("leg_of")}
    kept = [v for v in verts if v.get("id") not in way]
    region = {v.get("id"): v.get("region") for v in kept}
    edges = [
        e for e in data.get("edges") or [] if e.get("src") not in way and e.get("dst") not in way
    ]
    for v in verts:
        key = v.get("leg_of") if isinstance(v, dict) else None
        if not key or any(f"{e['src']}-{e['dst']}" == key for e in edges):
            continue
        src, dst = (int(x) for x in str(key).split("-"))
        ways = {w.get("id") for w in verts if isinstance(w, dict) and w.get("leg_of") == key}
        last = next(
            (e for e in data["edges"] if e.get("src") in ways and e.get("dst") == dst), None
        )
        if last is None:
            raise ValueError(f"the legs of edge {key} do not end at u{dst}")
        edges.append({"src": src, "dst": dst, "target": region.get(dst),
                      "safety": last.get("safety"), "safety_kind": last.get("safety_kind")})  # fmt: skip
    edges.sort(key=lambda e: (e["src"], e["dst"]))
    return {**data, "vertices": kept, "edges": edges}
