"""Subgoal regions that no state satisfies, found before training.

A vertex region of the abstract graph (an edge's target) is a Boolean combination of the
world's atoms; a world that can decide whether one is empty says so through its
:class:`~dirl_cli.envs.abilities.RegionEmptiness` (rooms: exactly, since every atom is about
an axis-aligned box). Worlds without it are not checked (nothing is said), nor regions it
cannot decide.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class EmptyRegion:
    vertex: int
    text: str  # the region's predicate
    why: str = ""  # the world's reason (its EmptinessReason), "" where it gives none


@dataclass(frozen=True)
class RegionReport:
    empty: list[EmptyRegion]
    blocks_every_path: bool  # no route from the initial vertex to a final one avoids them

    def lines(self) -> list[str]:
        out = [
            f"subgoal u{r.vertex}: no state satisfies `{r.text}`: {r.why}, so every edge into it fails"
            if r.why
            else f"subgoal u{r.vertex}: no state satisfies `{r.text}` (its predicates' boxes do "
            "not overlap), so every edge into it fails"
            for r in self.empty
        ]
        if self.empty and self.blocks_every_path:
            see = ("`dirl probe` shows what each coordinate and atom reach" if any(r.why for r in self.empty)
                   else "`dirl show` draws the rooms and their boxes")
            out.append("every route of the spec's graph passes an empty subgoal: the task cannot succeed; "
                       f"change the spec ({see})")  # fmt: skip
        return out


def empty_regions(task: Any) -> RegionReport | None:
    """The vertex regions of ``task``'s graph that no state satisfies, or None where the
    world cannot decide emptiness (it has no :class:`RegionEmptiness`)."""
    from dirl_cli.envs.abilities import EmptinessReason, RegionEmptiness, get

    emptiness = get(task, RegionEmptiness)
    reason = get(task, EmptinessReason)
    if emptiness is None:
        return None
    from dirl_cli.bind import bind_task
    from dirl_cli.spec.printer import to_text

    bound = bind_task(task)  # binds the atoms; builds no simulator
    graph = bound.graph
    empty = []
    for v in graph.vertices:
        if v.id == graph.initial:
            continue
        value = bound.pred_fn(v.region)
        if emptiness.region_empty(v.region, value):
            text = to_text(v.region)
            why = (reason.why_empty(v.region, value) if reason is not None else None) or ""
            if why.startswith(f"`{text}` "):  # the region is that one atom
                why = "it " + why[len(text) + 3 :]
            empty.append(EmptyRegion(v.id, text, why))
    bad = {r.vertex for r in empty}
    seen, todo = {graph.initial}, [graph.initial]
    while todo:
        u = todo.pop()
        for e in graph.outgoing(u):
            if e.dst not in bad and e.dst not in seen:
                seen.add(e.dst)
                todo.append(e.dst)
    blocked = not any(f in seen for f in graph.finals)
    return RegionReport(empty, blocked)
