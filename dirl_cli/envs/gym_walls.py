"""Walls of a `kind: gymnasium` world over two observation coordinates (``walls:``).

::

    walls:
      dims: [x, y]          # the two coordinates the walls stand on
      maze: env             # the env's own `maze_map` (its kwargs, or the registered id's)
      # maze: [[1, 1, 1, 1], [1, 0, 0, 1], [1, 1, 1, 1]]   # or written out: 1 is a wall
      cell: 1.0             # a maze cell's side (default: `maze_size_scaling`, else 1)
      boxes:                # and/or walls as boxes on dims
        - {low: [-1.5, -0.5], high: [0.5, 0.5]}
      extent: {low: [-3, -3], high: [3, 3]}   # the world's edge (a maze's is its map)
      route: false          # true: shape edge rewards along the free cells (off by default)

A maze map lies as gymnasium-robotics lays it: row 0 on top, cell ``(i, j)`` centred at
``x = (j + 1/2) cell - width cell / 2``, ``y = height cell / 2 - (i + 1/2) cell``; ``1`` is a
wall, anything else (``0``, ``"g"``, ``"r"``, ``"c"``) free. Either way the walls become
one :class:`WallGrid`: the plane cut into cells by every wall's coordinates, each cell
free or blocked, inside the world's extent. What that gives: which regions no free state
reaches (``dirl check``), and the walls in pictures. Imports numpy only (gymnasium only
to read a registered id's ``maze_map``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from dirl_cli.core.errors import KeyProblem, did_you_mean

__all__ = [
    "WallGrid",
    "WallsProblem",
    "cell_centre",
    "cell_of",
    "cell_route",
    "check_walls_yaml",
    "segment_clear",
    "wall_grid",
]

KEYS = ("dims", "maze", "cell", "boxes", "extent", "route")
MAX_CELLS = 250_000
MAX_BOXES = 10_000


class WallsProblem(KeyProblem):
    """A problem at ``keys`` of the env file (under ``walls``)."""

    section = ("walls",)


@dataclass(frozen=True)
class WallGrid:
    """The plane over observation coordinates ``dims`` cut into cells: column edges ``xs``,
    row edges ``ys`` (increasing); ``blocked[i, j]`` is cell ``[xs[i], xs[i+1]] x [ys[j],
    ys[j+1]]``. Cells outside the extent are not in the grid; ``source`` says where the walls
    came from (``maze``, ``boxes``)."""

    dims: tuple[int, int]
    xs: np.ndarray
    ys: np.ndarray
    blocked: np.ndarray
    source: str

    @property
    def extent(self) -> tuple[tuple[float, float], tuple[float, float]]:
        return (float(self.xs[0]), float(self.ys[0])), (float(self.xs[-1]), float(self.ys[-1]))

    def free_cells(self) -> list[tuple[tuple[float, float], tuple[float, float]]]:
        """``((x0, y0), (x1, y1))`` of each free cell."""
        return [
            ((float(self.xs[i]), float(self.ys[j])), (float(self.xs[i + 1]), float(self.ys[j + 1])))
            for i, j in zip(*np.nonzero(~self.blocked), strict=True)
        ]

    def wall_boxes(self) -> list[tuple[tuple[float, float], tuple[float, float]]]:
        """``((x0, y0), (x1, y1))`` of each blocked cell (for pictures)."""
        return [
            ((float(self.xs[i]), float(self.ys[j])), (float(self.xs[i + 1]), float(self.ys[j + 1])))
            for i, j in zip(*np.nonzero(self.blocked), strict=True)
        ]

    def is_free(self, pts: np.ndarray) -> np.ndarray:
        """Whether each point ``(n, 2)`` lies in a free cell (on a wall's face counts as free)."""
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        inside = (
            (pts[:, 0] >= self.xs[0]) & (pts[:, 0] <= self.xs[-1])
            & (pts[:, 1] >= self.ys[0]) & (pts[:, 1] <= self.ys[-1])
        )  # fmt: skip
        i = np.clip(np.searchsorted(self.xs, pts[:, 0], side="right") - 1, 0, len(self.xs) - 2)
        j = np.clip(np.searchsorted(self.ys, pts[:, 1], side="right") - 1, 0, len(self.ys) - 2)
        return inside & ~self.blocked[i, j]


def _number(v: Any, where: tuple) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise WallsProblem("must be a finite number", *where)
    return float(v)


def _pair(v: Any, where: tuple) -> tuple[float, float]:
    if not isinstance(v, list) or len(v) != 2:
        raise WallsProblem("must be a list of 2 numbers (one per dim)", *where)
    return _number(v[0], (*where, 0)), _number(v[1], (*where, 1))


def _lowhigh(v: Any, where: tuple) -> tuple[tuple[float, float], tuple[float, float]]:
    if not isinstance(v, dict) or set(v) != {"low", "high"}:
        raise WallsProblem("a box is `{low: [x0, y0], high: [x1, y1]}`", *where)
    low, high = _pair(v["low"], (*where, "low")), _pair(v["high"], (*where, "high"))
    if low[0] >= high[0] or low[1] >= high[1]:
        raise WallsProblem("`low` must be below `high` in both dims", *where)
    return low, high


def _dims(v: Any, names: Sequence[str], obs_dim: int | None) -> tuple[int, int]:
    if not isinstance(v, list) or len(v) != 2:
        raise WallsProblem(
            "`dims` names the two observation coordinates the walls stand on", "dims"
        )
    out = []
    for i, d in enumerate(v):
        if isinstance(d, str):
            if names and d not in names:
                raise WallsProblem(
                    f"`{d}` names no observation coordinate{did_you_mean(d, list(names))}",
                    "dims",
                    i,
                )
            if not names:
                raise WallsProblem(
                    f"`{d}`: name the coordinates with `names:` under `observation:`", "dims", i
                )
            out.append(list(names).index(d))
        elif isinstance(d, int) and not isinstance(d, bool) and d >= 0:
            if obs_dim is not None and d >= obs_dim:
                raise WallsProblem(
                    f"position {d} is outside the observation's {obs_dim} coordinates", "dims", i
                )
            out.append(d)
        else:
            raise WallsProblem("each dim is a coordinate name or a position", "dims", i)
    if out[0] == out[1]:
        raise WallsProblem("the two dims must differ", "dims")
    return out[0], out[1]


def _maze_rows(v: Any, where: tuple) -> list[list[Any]]:
    if not isinstance(v, list) or not v or not all(isinstance(r, list) and r for r in v):
        raise WallsProblem("a maze map is a list of rows, each a list of cells (1: wall)", *where)
    width = len(v[0])
    for i, r in enumerate(v):
        if len(r) != width:
            raise WallsProblem(f"row {i} has {len(r)} cells, row 0 has {width}", *where, i)
        for j, c in enumerate(r):
            if not (isinstance(c, int | str) and not isinstance(c, bool)):
                raise WallsProblem("a cell is 1 (a wall), 0 or a letter (free)", *where, i, j)
    if len(v) * width > MAX_CELLS:
        raise WallsProblem(f"a maze map has at most {MAX_CELLS} cells", *where)
    return v


def check_walls_yaml(value: Any, names: Sequence[str], obs_dim: int | None = None) -> None:
    """The structure of ``walls:`` (no env needed; ``maze: env`` is read when the env is)."""
    _parse(value, names, obs_dim)


def _parse(value: Any, names: Sequence[str], obs_dim: int | None):
    if not isinstance(value, dict):
        raise WallsProblem("`walls` is a mapping: `{dims: [x, y], maze: env}` or `{dims, boxes}`")
    for k in value:
        if k not in KEYS:
            raise WallsProblem(f"unknown key `{k}`{did_you_mean(str(k), KEYS)}", k)
    if "dims" not in value:
        raise WallsProblem("`walls` needs `dims`, the two coordinates the walls stand on")
    dims = _dims(value["dims"], names, obs_dim)
    if "maze" not in value and "boxes" not in value:
        raise WallsProblem("give `maze` (env, or a map) or `boxes` (or both)")
    maze = value.get("maze")
    if maze is not None and maze != "env":
        maze = _maze_rows(maze, ("maze",))
    cell = None if value.get("cell") is None else _number(value["cell"], ("cell",))
    if cell is not None and cell <= 0:
        raise WallsProblem("`cell` must be positive", "cell")
    boxes = value.get("boxes") or []
    if not isinstance(boxes, list) or len(boxes) > MAX_BOXES:
        raise WallsProblem(f"`boxes` is a list of at most {MAX_BOXES} boxes", "boxes")
    boxes = [_lowhigh(b, ("boxes", i)) for i, b in enumerate(boxes)]
    extent = None if value.get("extent") is None else _lowhigh(value["extent"], ("extent",))
    if not isinstance(value.get("route", False), bool):
        raise WallsProblem("`route` is true or false", "route")
    if maze is None and extent is None and not boxes:
        raise WallsProblem("`boxes` is empty")
    return dims, maze, cell, boxes, extent


def shapes_route(defn: Any) -> bool:
    """``walls.route``: whether edge rewards follow the route along the free cells."""
    return isinstance(defn.walls, dict) and defn.walls.get("route") is True


def env_maze_map(defn: Any) -> tuple[list[list[Any]], float]:
    """``maze_map`` and ``maze_size_scaling`` of the env: its kwargs', else the registered id's."""
    kwargs = dict(defn.kwargs or {})
    registered: dict[str, Any] = {}
    env_id = str(defn.env_id)
    attr = env_id.partition(":")[2] if ":" in env_id else env_id
    try:
        import gymnasium as gym

        if attr in gym.envs.registry:
            registered = dict(gym.spec(attr).kwargs or {})
    except ImportError:
        registered = {}
    found = kwargs.get("maze_map", registered.get("maze_map"))
    if found is None:
        raise WallsProblem(
            f"`maze: env`, but `{defn.env_id}` takes no `maze_map` in its kwargs (write the map "
            "under `maze:`)",
            "maze",
        )
    scale = kwargs.get("maze_size_scaling", registered.get("maze_size_scaling", 1.0))
    return _maze_rows(found, ("maze",)), float(scale)


def wall_grid(
    defn: Any, names: Sequence[str], obs_dim: int | None, bounds: Any = None
) -> WallGrid | None:
    """The env file's walls as a :class:`WallGrid` (None without ``walls:``); ``bounds``:
    the observation space's ``(low, high)``, the extent of walls given as boxes only."""
    if defn.walls is None:
        return None
    dims, maze, cell, boxes, extent = _parse(defn.walls, names, obs_dim)
    blocked_boxes = list(boxes)
    if maze is not None:
        rows, scale = env_maze_map(defn) if maze == "env" else (maze, 1.0)
        side = cell if cell is not None else scale
        h, w = len(rows), len(rows[0])
        x0, y0 = -w * side / 2.0, -h * side / 2.0
        if extent is None:
            extent = ((x0, y0), (x0 + w * side, y0 + h * side))
        for i, r in enumerate(rows):
            for j, c in enumerate(r):
                if c == 1 or c == "1":
                    lo = (x0 + j * side, y0 + (h - 1 - i) * side)
                    blocked_boxes.append((lo, (lo[0] + side, lo[1] + side)))
    if extent is None:
        if bounds is not None:
            lo, hi = bounds
            lo = (float(lo[dims[0]]), float(lo[dims[1]]))
            hi = (float(hi[dims[0]]), float(hi[dims[1]]))
        else:
            lo, hi = (-math.inf, -math.inf), (math.inf, math.inf)
        if not all(math.isfinite(v) for v in (*lo, *hi)):  # the walls' own span, and beyond
            span_lo = [min(b[0][k] for b in blocked_boxes) for k in (0, 1)]
            span_hi = [max(b[1][k] for b in blocked_boxes) for k in (0, 1)]
            lo = tuple(v if math.isfinite(v) else s - 1e6 for v, s in zip(lo, span_lo, strict=True))
            hi = tuple(v if math.isfinite(v) else s + 1e6 for v, s in zip(hi, span_hi, strict=True))
        extent = (lo, hi)
    (ex0, ey0), (ex1, ey1) = extent
    xs = {ex0, ex1} | {min(max(b[k][0], ex0), ex1) for b in blocked_boxes for k in (0, 1)}
    ys = {ey0, ey1} | {min(max(b[k][1], ey0), ey1) for b in blocked_boxes for k in (0, 1)}
    xs_a, ys_a = np.array(sorted(xs)), np.array(sorted(ys))
    if (len(xs_a) - 1) * (len(ys_a) - 1) > 4 * MAX_CELLS:
        raise WallsProblem("the walls cut the plane into too many cells")
    cx = 0.5 * (xs_a[1:] + xs_a[:-1])
    cy = 0.5 * (ys_a[1:] + ys_a[:-1])
    blocked = np.zeros((len(cx), len(cy)), dtype=bool)
    for (bx0, by0), (bx1, by1) in blocked_boxes:
        blocked |= ((cx >= bx0) & (cx <= bx1))[:, None] & ((cy >= by0) & (cy <= by1))[None, :]
    return WallGrid(dims, xs_a, ys_a, blocked, "maze" if maze is not None else "boxes")


# ---- routes along the free cells -------------------------------------------------------

_MOVES = ((1, 0), (-1, 0), (0, 1), (0, -1))


def cell_of(grid: WallGrid, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The cell ``(i, j)`` of each point ``(n, 2)`` (clipped to the grid)."""
    pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
    i = np.clip(np.searchsorted(grid.xs, pts[:, 0], side="right") - 1, 0, len(grid.xs) - 2)
    j = np.clip(np.searchsorted(grid.ys, pts[:, 1], side="right") - 1, 0, len(grid.ys) - 2)
    return i, j


def cell_centre(grid: WallGrid, i: int, j: int) -> tuple[float, float]:
    return (
        0.5 * float(grid.xs[i] + grid.xs[i + 1]),
        0.5 * float(grid.ys[j] + grid.ys[j + 1]),
    )


def cell_route(
    grid: WallGrid, start: tuple[int, int], goal: np.ndarray, usable: np.ndarray
) -> list[tuple[int, int]] | None:
    """The shortest route of cells from ``start`` to a cell of ``goal`` (bool, the grid's
    shape) through ``usable`` cells, each step to a cell sharing a side; of routes of the
    same length (between cell centres) the one with the fewest turns. ``[start]`` when the
    start cell is a goal; None when no route exists."""
    import heapq

    if goal[start]:
        return [start]
    n0, n1 = usable.shape
    best: dict[tuple[int, int, int], tuple[float, int]] = {}
    prev: dict[tuple[int, int, int], tuple[int, int, int] | None] = {}
    heap: list[tuple[float, int, int, int, int]] = []
    for d in range(4):
        key = (start[0], start[1], d)
        best[key], prev[key] = (0.0, 0), None
        heap.append((0.0, 0, start[0], start[1], d))
    heapq.heapify(heap)
    while heap:
        dist, turns, i, j, d = heapq.heappop(heap)
        if best.get((i, j, d), (math.inf, 0)) < (dist, turns):
            continue
        if goal[i, j]:
            out, key = [], (i, j, d)
            while key is not None:
                out.append((key[0], key[1]))
                key = prev[key]
            route = [out[-1]]
            for c in reversed(out[:-1]):
                if c != route[-1]:
                    route.append(c)
            return route
        ci = cell_centre(grid, i, j)
        for nd, (di, dj) in enumerate(_MOVES):
            a, b = i + di, j + dj
            if not (0 <= a < n0 and 0 <= b < n1) or not usable[a, b] or grid.blocked[a, b]:
                continue
            cn = cell_centre(grid, a, b)
            step = abs(cn[0] - ci[0]) + abs(cn[1] - ci[1])
            cost = (dist + step, turns + (1 if (i, j) != start and nd != d else 0))
            key = (a, b, nd)
            if cost < best.get(key, (math.inf, 0)):
                best[key], prev[key] = cost, (i, j, d)
                heapq.heappush(heap, (*cost, a, b, nd))
    return None


def segment_clear(grid: WallGrid, p: Sequence[float], q: Sequence[float], clearance: float) -> bool:
    """Whether every point of the segment ``p``-``q`` is at least ``clearance`` (on each axis
    and diagonal) from a wall or the world's edge: sampled every ``clearance / 2``."""
    p, q = np.asarray(p, dtype=np.float64), np.asarray(q, dtype=np.float64)
    n = max(2, math.ceil(float(np.linalg.norm(q - p)) / max(clearance / 2, 1e-9)) + 1)
    t = np.linspace(0.0, 1.0, n)[:, None]
    line = p + t * (q - p)
    c, r = clearance, clearance / math.sqrt(2.0)
    offsets = np.array(
        [[0, 0], [c, 0], [-c, 0], [0, c], [0, -c], [r, r], [r, -r], [-r, r], [-r, -r]]
    )
    return bool(grid.is_free((line[:, None, :] + offsets[None, :, :]).reshape(-1, 2)).all())
