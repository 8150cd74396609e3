"""Subgoals of a `kind: gymnasium` task that no state satisfies, found before training.

Every gymnasium world declares its observation space's bounds, and an env file may
declare walls (:mod:`dirl_cli.envs.gym_walls`). A vertex region's program (its atoms'
programs joined by min and max) is bounded over the box of the observation space by
interval arithmetic (:mod:`dirl_cli.predicates.intervals`); where even the upper bound is
not positive, no observation satisfies the region. With walls, the same is asked of every
free cell of the walls' grid. The bounds are sound, so a region said to be empty is empty
(a region not said to be empty may still be: nothing is claimed for it). Predicates of a
module without a program (no ``primitive()``) are not judged.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = ["GymEmptyRegion", "GymRegionReport", "empty_regions"]


@dataclass(frozen=True)
class GymEmptyRegion:
    vertex: int
    text: str  # the region's predicate
    why: str  # the atom and the bound, in words


@dataclass(frozen=True)
class GymRegionReport:
    empty: list[GymEmptyRegion]
    blocks_every_path: bool

    def lines(self) -> list[str]:
        out = [f"subgoal u{r.vertex}: no state satisfies `{r.text}`: {r.why}, so every edge into it fails" for r in self.empty]
        if self.empty and self.blocks_every_path:
            out.append(
                "every route of the spec's graph passes an empty subgoal: the task cannot "
                "succeed; change the spec (`dirl probe` shows each coordinate's range)"
            )
        return out


def empty_regions(task: Any) -> GymRegionReport | None:
    """The vertex regions of a gymnasium ``task``'s graph that no observation within the
    observation space's bounds (and outside the declared walls) satisfies."""
    from dirl_cli.bind import bind_task
    from dirl_cli.envs.gym_emptiness import region_why
    from dirl_cli.spec.printer import to_text

    bound = bind_task(task)  # binds the atoms; builds no simulator
    graph = bound.graph
    empty = []
    for v in graph.vertices:
        if v.id == graph.initial:
            continue
        why = region_why(task.env, v.region, bound.fns)
        if why is not None:
            text = to_text(v.region)
            if why.startswith(f"`{text}` "):  # the region is that one atom
                why = "it " + why[len(text) + 3 :]
            empty.append(GymEmptyRegion(v.id, text, why))
    bad = {r.vertex for r in empty}
    seen, todo = {graph.initial}, [graph.initial]
    while todo:
        u = todo.pop()
        for e in graph.outgoing(u):
            if e.dst not in bad and e.dst not in seen:
                seen.add(e.dst)
                todo.append(e.dst)
    return GymRegionReport(empty, not any(f in seen for f in graph.finals))

