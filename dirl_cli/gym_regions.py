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

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from dirl_cli.errors import DirlError
from dirl_cli.predicates.intervals import bounds
from dirl_cli.predicates.program import const, maximum, minimum, program_of
from dirl_cli.spec.ast import And, Atom, Const, Not, Or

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


def region_program(pred: Any, fns: dict, obs_dim: int) -> Any:
    """The program of a region (``&`` min, ``|`` max, ``!`` minus), or None when one of its
    atoms has no program."""
    if isinstance(pred, Atom):
        return program_of(fns[pred], obs_dim, f"`{pred.name}`")
    if isinstance(pred, Const):
        return const(math.inf if pred.value else -math.inf)
    if isinstance(pred, Not):
        e = region_program(pred.arg, fns, obs_dim)
        return None if e is None else -e
    if isinstance(pred, And | Or):
        a = region_program(pred.left, fns, obs_dim)
        b = region_program(pred.right, fns, obs_dim)
        if a is None or b is None:
            return None
        return (minimum if isinstance(pred, And) else maximum)(a, b)
    return None


def _fmt(v: float) -> str:
    return f"{v:g}"


def _ranges(dims: list[int], low: np.ndarray, high: np.ndarray, names: list[str]) -> str:
    return ", ".join(f"{names[i]} in [{_fmt(low[i])}, {_fmt(high[i])}]" for i in dims)


def _conjuncts(pred: Any) -> list[Any]:
    if isinstance(pred, And):
        return _conjuncts(pred.left) + _conjuncts(pred.right)
    return [pred]


def _why(region: Any, program: Any, fns, obs_dim, low, high, names, grid) -> str | None:
    """Why ``region`` is empty (None: not shown empty)."""
    from dirl_cli.predicates.program import obs_dims
    from dirl_cli.spec.printer import to_text

    def atom_expr(p):
        return region_program(p, fns, obs_dim)

    top = bounds(program, low, high)[1]
    parts = [(p, atom_expr(p)) for p in _conjuncts(region)]
    if top <= 0:
        for p, e in parts:
            if e is None:
                continue
            hi = bounds(e, low, high)[1]
            if hi <= 0:
                dims = sorted(obs_dims(e))
                return (
                    f"`{to_text(p)}` is never true within the observation space's bounds "
                    f"({_ranges(dims, low, high, names)}): at most {_fmt(hi)}"
                )
        return "its predicates are never true together within the observation space's bounds"
    if grid is None:
        return None
    a, b = grid.dims
    (ex0, ey0), (ex1, ey1) = grid.extent
    lo, hi = low.copy(), high.copy()
    lo[a], hi[a] = max(lo[a], ex0), min(hi[a], ex1)
    lo[b], hi[b] = max(lo[b], ey0), min(hi[b], ey1)
    world = f"{names[a]} in [{_fmt(ex0)}, {_fmt(ex1)}], {names[b]} in [{_fmt(ey0)}, {_fmt(ey1)}]"
    what = "the maze" if grid.source == "maze" else "the walls' extent"
    if lo[a] > hi[a] or lo[b] > hi[b] or bounds(program, lo, hi)[1] <= 0:
        culprit = next(
            (p for p, e in parts if e is not None and (lo[a] > hi[a] or lo[b] > hi[b] or bounds(e, lo, hi)[1] <= 0)),
            None,
        )
        name = f"`{to_text(culprit)}`" if culprit is not None else "it"
        return f"{name} lies outside the world ({what}: {world})"
    for (x0, y0), (x1, y1) in grid.free_cells():
        lo[a], hi[a], lo[b], hi[b] = x0, x1, y0, y1
        if bounds(program, lo, hi)[1] > 0:
            return None
    culprit = next(
        (
            p
            for p, e in parts
            if e is not None and all(
                bounds(e, _cell(low, high, a, b, c), _cell(low, high, a, b, c, True))[1] <= 0
                for c in grid.free_cells()
            )
        ),
        None,
    )
    name = f"`{to_text(culprit)}`" if culprit is not None else "it"
    return f"{name} lies inside {'a wall of the maze' if grid.source == 'maze' else 'the declared walls'} (no free cell of the walls' grid reaches it)"


def _cell(low, high, a, b, c, upper=False):
    out = (high if upper else low).copy()
    (x0, y0), (x1, y1) = c
    out[a], out[b] = (x1, y1) if upper else (x0, y0)
    return out


def empty_regions(task: Any) -> GymRegionReport | None:
    """The vertex regions of a gymnasium ``task``'s graph that no observation within the
    observation space's bounds (and outside the declared walls) satisfies."""
    from dirl_cli.bind import bind_task
    from dirl_cli.envs.gymnasium_env import observation_bounds, observation_names, walls_of
    from dirl_cli.spec.printer import to_text

    bound = bind_task(task)  # binds the atoms; builds no simulator
    names = [str(n) for n in observation_names(task.env)]
    low, high = (np.asarray(v, dtype=np.float64).copy() for v in observation_bounds(task.env))
    obs_dim = len(low)
    grid = walls_of(task.env)
    graph = bound.graph
    empty = []
    for v in graph.vertices:
        if v.id == graph.initial:
            continue
        try:
            program = region_program(v.region, bound.fns, obs_dim)
        except DirlError:  # a predicate whose program does not fit is judged at training
            continue
        if program is None:  # a module's predicate without a program: not judged
            continue
        why = _why(v.region, program, bound.fns, obs_dim, low, high, names, grid)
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

