"""Subgoal regions that no state satisfies, found before training (rooms: decided exactly).

A vertex region of the abstract graph (an edge's target) is a Boolean combination of the
world's atoms. In the rooms world every atom is about an axis-aligned box (``reach``: the
open centre box; ``avoid``: outside the closed one), so a region's truth is constant on
each cell, edge and corner of the grid cut by the boxes' coordinates: testing one point
of each (the coordinates themselves and the midpoints between them, on free ground)
decides whether the region is empty. Other worlds are not checked (nothing is said).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class EmptyRegion:
    vertex: int
    text: str  # the region's predicate


@dataclass(frozen=True)
class RegionReport:
    empty: list[EmptyRegion]
    blocks_every_path: bool  # no route from the initial vertex to a final one avoids them

    def lines(self) -> list[str]:
        out = [
            f"subgoal u{r.vertex}: no state satisfies `{r.text}` (its predicates' boxes do "
            "not overlap), so every edge into it fails"
            for r in self.empty
        ]
        if self.empty and self.blocks_every_path:
            out.append("every route of the spec's graph passes an empty subgoal: the task cannot succeed; "
                       "change the spec (`dirl show` draws the rooms and their boxes)")  # fmt: skip
        return out


def _candidates(world: Any) -> np.ndarray:
    """One point of every cell, edge and corner of the grid cut by every room's and centre
    box's coordinates, on free ground."""
    axes = []
    for k, n in enumerate((world.rows, world.cols)):
        xs = {0.0}
        for i in range(n):
            lo = world.period * i
            c_lo, c_hi = world.centre_box((i, i))
            xs |= {lo, lo + world.room_size, float(c_lo[k]), float(c_hi[k])}
        xs = np.array(sorted(xs))
        axes.append(np.union1d(xs, 0.5 * (xs[1:] + xs[:-1])))
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 2)
    return pts[world.is_free(pts)]


def empty_regions(task: Any) -> RegionReport | None:
    """The vertex regions of ``task``'s graph that no state satisfies (rooms worlds), or None
    where the world is not one this can decide."""
    from dirl_cli.envdefs import GymnasiumEnvDef, RoomsEnvDef

    if isinstance(task.env, GymnasiumEnvDef):  # observation bounds and declared walls
        from dirl_cli.gym_regions import empty_regions as gym_empty

        return gym_empty(task)
    if not isinstance(task.env, RoomsEnvDef):
        return None
    from dirl_cli.bind import bind_task
    from dirl_cli.envs.rooms import RoomsWorld
    from dirl_cli.spec.printer import to_text

    bound = bind_task(task)  # binds the atoms; builds no simulator
    graph = bound.graph
    pts = _candidates(RoomsWorld(task.env))
    empty = []
    for v in graph.vertices:
        if v.id == graph.initial:
            continue
        values = np.asarray(bound.pred_fn(v.region)(pts), dtype=np.float64)
        if not (values > 0).any():
            empty.append(EmptyRegion(v.id, to_text(v.region)))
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
