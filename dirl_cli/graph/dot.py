"""Graphviz DOT for abstract graphs, optionally annotated with training results.

Stable output: vertices and edges in id order. An invisible ``start`` node points at the
initial vertex; final vertices are doublecircles; edge labels show the target and, when
it is not trivial, the safety set. With ``stats`` (per-edge estimates from a run) labels
also show p-hat and its interval; the chosen path is bold and untrained edges are grey.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from itertools import pairwise
from typing import Any

from dirl_cli.graph.abstract import AbstractGraph, Always
from dirl_cli.spec.ast import Const
from dirl_cli.spec.printer import to_text


def quote(s: str) -> str:
    """A DOT string literal; real newlines become DOT's centred line breaks."""
    body = s.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
    return '"' + body + '"'


def preamble(name: str) -> list[str]:
    """The first lines of a left-to-right digraph ``name`` with an invisible ``start`` node
    (shared with the reward machine's DOT)."""
    return [
        f"digraph {quote(name)} {{",
        "  rankdir=LR;",
        '  node [shape=circle, fontname="Helvetica"];',
        '  edge [fontname="Helvetica", fontsize=10];',
        "  start [shape=point, style=invis];",
    ]


def edge_label(graph: AbstractGraph, e) -> str:
    label = to_text(graph.target(e))
    trivial = isinstance(e.safety, Always) and e.safety.pred == Const(True)
    if not trivial:
        label += f"\nsafe: {e.safety.text()}"
    return label


def to_dot(
    graph: AbstractGraph,
    *,
    name: str = "dirl",
    stats: Mapping[str, Mapping[str, Any]] | None = None,
    path: Sequence[int] | None = None,
) -> str:
    """DOT text. ``stats`` maps edge keys ("src-dst") to {"estimate", "ci95", ...}."""
    finals = set(graph.finals)
    on_path = set()
    if path:
        on_path = {f"{a}-{b}" for a, b in pairwise(path)}
    lines = preamble(name)
    for v in graph.vertices:
        shape = "doublecircle" if v.id in finals else "circle"
        region = "S (initial)" if v.id == graph.initial else to_text(v.region)
        lines.append(
            f"  u{v.id} [shape={shape}, label={quote(f'u{v.id}')}, tooltip={quote(region)}, xlabel={quote(region)}];"
        )
    lines.append(f"  start -> u{graph.initial};")
    for e in graph.edges:
        label = edge_label(graph, e)
        attrs = []
        if stats is not None:
            st = stats.get(e.key)
            if st is None or st.get("estimate") is None:
                attrs += ["color=grey", "fontcolor=grey", "style=dashed"]
                label += "\n(not trained)"
            else:
                lo, hi = st.get("ci95", (None, None))
                label += f"\np = {st['estimate']:.3f}"
                if lo is not None:
                    label += f" [{lo:.3f}, {hi:.3f}]"
        if e.key in on_path:
            attrs += ["style=bold", "penwidth=2.5"]
        attrs.insert(0, f"label={quote(label)}")
        lines.append(f"  u{e.src} -> u{e.dst} [{', '.join(attrs)}];")
    lines.append("}")
    return "\n".join(lines) + "\n"
