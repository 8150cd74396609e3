"""The world abilities of the rooms kind (:mod:`dirl_cli.envs.abilities`), built from its
env definition, and the env file's light checks. ``ENV_KINDS["rooms"]`` names :func:`of`
for every ability it declares."""

from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from dirl_cli.envs.rooms.envdef import RoomsEnvDef

STEPS_PER_EDGE = 21
"""Steps per edge of every shipped rooms task and the benchmark grid (docs/benchmarks.md)."""


@lru_cache(maxsize=16)
def _world(defn: RoomsEnvDef) -> Any:
    from dirl_cli.envs.rooms.sim import RoomsWorld

    return RoomsWorld(defn)


def candidates(world: Any) -> np.ndarray:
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
        # sorted set, not np.union1d: the same numbers, without importing numpy.ma
        axes.append(np.array(sorted({*xs.tolist(), *(0.5 * (xs[1:] + xs[:-1])).tolist()})))
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 2)
    return pts[world.is_free(pts)]


class RoomsAbilities:
    """Every world ability of one rooms layout: route shaping and reachability through the
    doors, region sampling over the grid, exact emptiness of box regions, the text map, the
    picture, the time scale, the atoms' value bound and the failure advice."""

    def __init__(self, defn: RoomsEnvDef):
        self.defn = defn
        self.world = _world(defn)

    # RouteShaping
    def route_reward(self, target, safe):
        from dirl_cli.envs.rooms.route import route_shaped

        return route_shaped(self.world, target, safe)

    # Reachability: a step moves at most MAX_STEP per axis, so at most sqrt(2) * horizon of
    # L1 route
    def reachable(self, target, safe, starts: np.ndarray, horizon: int) -> np.ndarray:
        from dirl_cli.envs.rooms.route import reachable
        from dirl_cli.envs.rooms.sim import MAX_STEP

        longest = float(np.sqrt(2.0)) * MAX_STEP * horizon
        return reachable(self.world, target, safe, starts, longest)

    # RouteLength: the grid route's length, why none exists, subgoals that split it
    def route_steps(self, target, safe, starts: np.ndarray) -> np.ndarray | None:
        from dirl_cli.envs.rooms.reach import RoomsRoutes

        return RoomsRoutes(self.world).route_steps(target, safe, starts)

    def why_unreachable(self, target, safe, starts: np.ndarray) -> str:
        from dirl_cli.envs.rooms.reach import RoomsRoutes

        return RoomsRoutes(self.world).why_unreachable(target, safe, starts)

    def waypoints(self, target, safe, starts: np.ndarray, steps: int) -> list[str] | None:
        from dirl_cli.envs.rooms.reach import RoomsRoutes

        return RoomsRoutes(self.world).waypoints(target, safe, starts, steps)

    # RegionSampling
    def in_start(self, states: np.ndarray) -> np.ndarray:
        w = self.world
        return ((states >= w.start_low) & (states <= w.start_high)).all(axis=1)

    def uniform_states(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return rng.uniform(self.world.low, self.world.high, size=(n, 2))

    # RegionEmptiness: every atom is about an axis-aligned box, so one point of each cell,
    # edge and corner of the grid cut by the boxes' coordinates decides it
    def region_empty(self, region: Any, value) -> bool:
        pts = _candidate_points(self.defn)
        return not (np.asarray(value(pts), dtype=np.float64) > 0).any()

    # TextMap
    def text_map(self, task: Any = None, graph: Any = None) -> str:
        from dirl_cli.envs.rooms.worldview import rooms_map

        return rooms_map(self.defn, self._marks(task, graph))

    def legend(self, task: Any, graph: Any, regions: dict[str, str]) -> str:
        from dirl_cli.envs.rooms.worldview import legend

        return legend(self._marks(task, graph), regions)

    def _marks(self, task: Any, graph: Any) -> Any:
        if task is None:
            return None
        from dirl_cli.envs.rooms.worldview import task_marks

        return task_marks(task, graph)

    # WorldPicture
    def draw(self, out: Path, title: str, task: Any = None, graph: Any = None) -> Path:
        from dirl_cli.envs.rooms.plots import plot_rooms

        return plot_rooms(self.defn, self._marks(task, graph), out, title)

    # TimeScale
    def steps_per_edge(self) -> int:
        return STEPS_PER_EDGE

    def describe(self) -> str:
        return f"the rooms worlds' measured {STEPS_PER_EDGE} steps"

    # ValueBound: the grid's L1 extent (no point is farther from a box)
    def atom_bound(self) -> float:
        d = self.defn
        return float(d.period) * float(d.grid[0] + d.grid[1])

    # EdgeAdvice
    def closest(self, best: float, where: np.ndarray, finals: np.ndarray) -> str:
        from dirl_cli.envs.rooms.advice import RoomsAdvice

        return RoomsAdvice(self.world).closest(best, where, finals)

    def advice(self, bound: Any, edge: Any, starts: np.ndarray) -> list[str]:
        from dirl_cli.envs.rooms.advice import RoomsAdvice

        return RoomsAdvice(self.world).advice(bound, edge, starts)


@lru_cache(maxsize=16)
def _candidate_points(defn: RoomsEnvDef) -> np.ndarray:
    return candidates(_world(defn))


def of(defn: RoomsEnvDef) -> RoomsAbilities:
    """The factory ``ENV_KINDS["rooms"]`` names for each ability."""
    return RoomsAbilities(defn)


def check_file(d: RoomsEnvDef, loc: Any) -> None:
    """A rooms world's grid, rooms, doors and geometry, located at the offending key."""
    rows, cols = d.grid
    if rows < 1 or cols < 1:
        raise loc.error("`grid` needs at least one row and one column", "grid")
    if rows * cols > 10_000:
        raise loc.error(
            f"`grid` of {rows} x {cols} rooms is too large (at most 10000 rooms)", "grid"
        )
    for key in ("room_size", "wall"):
        if not math.isfinite(getattr(d, key)):
            raise loc.error(f"`{key}` must be a finite number", key)
    if not all(math.isfinite(x) for x in d.door):
        raise loc.error("`door` must be two finite numbers", "door")

    def in_grid(room, *keys):
        r, c = room
        if not (0 <= r < rows and 0 <= c < cols):
            raise loc.error(f"room ({r}, {c}) is outside the {rows} x {cols} grid", *keys)

    in_grid(d.start_room, "start_room")
    for i, (a, b) in enumerate(d.blocked_doors):
        in_grid(a, "blocked_doors", i, 0)
        in_grid(b, "blocked_doors", i, 1)
        if abs(a[0] - b[0]) + abs(a[1] - b[1]) != 1:
            raise loc.error(
                f"rooms {a} and {b} are not adjacent, so there is no door between them",
                "blocked_doors",
                i,
            )
    for i, room in enumerate(d.obstacles):
        in_grid(room, "obstacles", i)
    from dirl_cli.envs.rooms.sim import envdef_errors

    for problem in envdef_errors(d):  # the geometry limits the exact collision test needs
        key = problem.split(" ", 1)[0].rstrip(":")
        raise loc.error(problem, key if key in ("room_size", "wall", "door", "grid") else ())
