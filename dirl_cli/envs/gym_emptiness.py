"""Why a region of a `kind: gymnasium` world holds at no state: the observation space's
bounds and the declared walls (interval bounds of the region's program,
:mod:`dirl_cli.predicates.intervals`; sound, so a region said to be empty is empty).
Imports numpy only."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from dirl_cli.predicates.intervals import bounds
from dirl_cli.predicates.program import const, maximum, minimum, program_of
from dirl_cli.spec.ast import And, Atom, Const, Not, Or

__all__ = ["region_program", "region_why"]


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
            (
                p
                for p, e in parts
                if e is not None and (lo[a] > hi[a] or lo[b] > hi[b] or bounds(e, lo, hi)[1] <= 0)
            ),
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
            if e is not None
            and all(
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


def region_why(defn: Any, region: Any, fns: dict) -> str | None:
    """Why no state of the world ``defn`` satisfies ``region`` (its atoms bound to
    ``fns``), or None when that is not shown (a region of a module's predicates without
    programs is never judged)."""
    from dirl_cli.core.errors import DirlError
    from dirl_cli.envs.gymnasium_env import observation_bounds, observation_names, walls_of

    names = [str(n) for n in observation_names(defn)]
    low, high = (np.asarray(v, dtype=np.float64).copy() for v in observation_bounds(defn))
    try:
        program = region_program(region, fns, len(low))
    except DirlError:  # a program that does not fit the observation: judged at training
        return None
    if program is None:
        return None
    return _why(region, program, fns, len(low), low, high, names, walls_of(defn))
