"""The world abilities a `kind: gymnasium` env file gives (:mod:`dirl_cli.envs.abilities`).

* every gymnasium world: :class:`~dirl_cli.envs.abilities.RegionEmptiness` from the observation space's bounds (and
  the walls, when declared), :class:`~dirl_cli.envs.abilities.TimeScale` from the registered id's own time limit or
  the env file's ``TimeLimit``, :class:`~dirl_cli.envs.abilities.AtomScales` from rollouts of random actions;
* a world with ``walls:`` (:mod:`dirl_cli.envs.gym_walls`): :class:`~dirl_cli.envs.abilities.Reachability` along
  the free cells of the walls' plane, and :class:`~dirl_cli.envs.abilities.RouteShaping` there when ``walls.route:
  true`` (off by default: it solved PointMaze Medium's long edges, and never learned a
  short U-maze turn); :class:`~dirl_cli.envs.abilities.RouteLength` and
  :class:`~dirl_cli.envs.abilities.EdgeAdvice` along the free cells (:class:`MazeRoutes`).

Route shaping on the walls' plane: a raster of points ``h`` apart (a quarter of the
smallest cell) over the world's extent; a point is usable where it is free, the safe set
holds there (when the edge has one) or the target does; Dijkstra over the 8 neighbours
(steps ``h`` and ``h * sqrt 2``, a diagonal only where its midpoint is free) from the
points of the closed target gives each point its length of route, ``geo``. The *detour*
of a point is ``max(geo + target, 0)``, the extra length over the target's own distance,
and the shaped value of a state ``s`` is ``target(s)`` inside the target and ``target(s) -
detour(s)`` elsewhere (detour bilinear between the usable raster points around ``s``'s
position; the other coordinates of a raster point are 0 when target and safe set are
evaluated there). Success is still judged by the target alone.
"""

from __future__ import annotations

import heapq
import itertools
import math
import warnings
from typing import Any

import numpy as np

__all__ = [
    "Emptiness",
    "MazeRoutes",
    "ProbedScales",
    "RouteOnWalls",
    "WorldTime",
    "atom_scales",
    "emptiness",
    "reachability",
    "route",
    "routes",
    "time_scale",
]

MAX_RASTER = 200_000
OBS_FLOATS = 1 << 20
"""Observation values built at a time (8 MiB) where a predicate is evaluated over a raster:
a world of many coordinates never holds its whole raster's observation rows."""
MAX_STEPS_PER_EDGE = 200
"""The most steps per edge a world's time limit gives (MountainCar's own limit is 200,
the steps its shipped task's edges take)."""


class Emptiness:
    """:class:`~dirl_cli.envs.abilities.RegionEmptiness` and
    :class:`~dirl_cli.envs.abilities.EmptinessReason` of a gymnasium world: the observation
    space's bounds and the declared walls (:mod:`dirl_cli.envs.gym_emptiness`)."""

    def __init__(self, defn: Any):
        self.defn = defn

    def why_empty(self, region: Any, value: Any = None) -> str | None:
        from dirl_cli.envs.gym_emptiness import region_why
        from dirl_cli.envs.gymnasium_env import predicate_registry
        from dirl_cli.predicates.bind import bind_atoms

        fns = bind_atoms(region, predicate_registry(self.defn), self.defn)
        return region_why(self.defn, region, fns)

    def region_empty(self, region: Any, value: Any = None) -> bool | None:
        return True if self.why_empty(region, value) is not None else None


def emptiness(defn: Any) -> Emptiness:
    return Emptiness(defn)


class WorldTime:
    """:class:`~dirl_cli.envs.abilities.TimeScale` of a gymnasium world: its own time limit
    (the registered id's ``max_episode_steps``, or the env file's ``TimeLimit``), at most
    :data:`MAX_STEPS_PER_EDGE` (an edge is one part of an episode)."""

    def __init__(self, steps: int, source: str):
        self.limit, self.source = int(steps), source

    def steps_per_edge(self) -> int:
        return min(self.limit, MAX_STEPS_PER_EDGE)

    def describe(self) -> str:
        capped = f", capped at {MAX_STEPS_PER_EDGE}" if self.limit > MAX_STEPS_PER_EDGE else ""
        return f"{self.source}, {self.limit}{capped}"


def world_time_limit(defn: Any) -> tuple[int, str] | None:
    """``(steps, where from)`` of the world's own time limit, or None when it has none."""
    from dirl_cli.envs.gymnasium_env import time_limit

    own = time_limit(defn)
    if own is not None:
        return own, "the env file's TimeLimit"
    env_id = str(defn.env_id)
    attr = env_id.partition(":")[2] if ":" in env_id else env_id
    from dirl_cli.envs import wrappers as yw

    mod = env_id.partition(":")[0] if ":" in env_id else None
    if mod is not None and mod not in yw.PLUGINS:
        return None  # `module:Class`: a class states no registered limit (nothing imported)
    try:
        import gymnasium as gym

        if mod is not None:
            yw.import_plugin(mod)
        if attr in gym.envs.registry:
            steps = gym.spec(attr).max_episode_steps
            if steps:
                return int(steps), f"{attr}'s max_episode_steps"
    except Exception:  # an id that cannot be looked up has no time limit to give
        return None
    return None


def time_scale(defn: Any) -> WorldTime | None:
    found = world_time_limit(defn)
    return None if found is None else WorldTime(*found)


class ProbedScales:
    """:class:`~dirl_cli.envs.abilities.AtomScales` of a gymnasium world: each atom's span of
    values over :data:`~dirl_cli.envs.abilities.SCALE_EPISODES` rollouts of random actions from the world's start
    distribution (:func:`~dirl_cli.envs.probing.random_rollouts`, as ``dirl probe`` rolls
    them out). A user's world may observe positions beside speeds, whose atoms' values
    differ by 100x (Reacher)."""

    def __init__(self, defn: Any):
        self.defn = defn

    def scale_rollouts(
        self, sim: Any, steps: int, rng: np.random.Generator
    ) -> tuple[np.ndarray, int]:
        from dirl_cli.envs.abilities import SCALE_EPISODES
        from dirl_cli.envs.probing import random_rollouts

        obs, _, env_steps = random_rollouts(sim, SCALE_EPISODES, steps, rng)
        return obs, env_steps


def atom_scales(defn: Any) -> ProbedScales:
    return ProbedScales(defn)


class RouteOnWalls:
    """:class:`~dirl_cli.envs.abilities.RouteShaping` and :class:`~dirl_cli.envs.abilities.Reachability` on a world's walls (module docstring)."""

    def __init__(self, defn: Any):
        from dirl_cli.envs.gymnasium_env import observation_names, walls_of

        self.grid = walls_of(defn)
        self.obs_dim = len(observation_names(defn))
        self.defn = defn
        (x0, y0), (x1, y1) = self.grid.extent
        cells = np.concatenate([np.diff(self.grid.xs), np.diff(self.grid.ys)])
        h = float(cells[cells > 0].min()) / 4.0
        while ((x1 - x0) / h + 1) * ((y1 - y0) / h + 1) > MAX_RASTER:
            h *= 2.0
        self.h = h
        self.xs = np.arange(x0, x1 + h / 2, h)
        self.ys = np.arange(y0, y1 + h / 2, h)
        pts = np.stack(np.meshgrid(self.xs, self.ys, indexing="ij"), axis=-1).reshape(-1, 2)
        self.pts = pts
        self.free = self.grid.is_free(pts).reshape(len(self.xs), len(self.ys))

    @property
    def rows_end_with_obs(self) -> bool:
        from dirl_cli.envs.gymnasium_env import rows_end_with_observation

        return rows_end_with_observation(self.defn)

    def _obs(self, pts: np.ndarray) -> np.ndarray:
        o = np.zeros((len(pts), self.obs_dim))
        a, b = self.grid.dims
        o[:, a], o[:, b] = pts[:, 0], pts[:, 1]
        return o

    def _values(self, fn: Any, pts: np.ndarray) -> np.ndarray:
        """``fn``'s value (n,) at the observation of each of ``pts`` (its other coordinates
        0), the rows built :data:`OBS_FLOATS` values at a time (a predicate's value at a row
        depends on that row alone, so the values are the same as over all rows at once)."""
        step = max(1, OBS_FLOATS // max(self.obs_dim, 1))
        parts = [
            np.asarray(fn(self._obs(pts[k : k + step])), dtype=np.float64).reshape(-1)
            for k in range(0, len(pts), step)
        ]
        return np.concatenate(parts) if parts else np.zeros(0)

    def _geo(self, target, safe) -> tuple[np.ndarray, np.ndarray] | None:
        shape = self.free.shape
        tval = self._values(target, self.pts).reshape(shape)
        ok = self.free.copy()
        if safe is not None:
            ok &= self._values(safe, self.pts).reshape(shape) > 0
        ok |= self.free & (tval >= 0)
        goal = ok & (tval >= 0)
        if not goal.any():
            return None
        geo = np.full(shape, np.inf)
        heap = [(0.0, int(i), int(j)) for i, j in zip(*np.nonzero(goal), strict=True)]
        geo[goal] = 0.0
        heapq.heapify(heap)
        n0, n1 = shape
        mid_free = self._midpoints_free()
        while heap:
            d, i, j = heapq.heappop(heap)
            if d > geo[i, j]:
                continue
            for di in (-1, 0, 1):
                for dj in (-1, 0, 1):
                    if not (di or dj):
                        continue
                    a, b = i + di, j + dj
                    if not (0 <= a < n0 and 0 <= b < n1 and ok[a, b]):
                        continue
                    if di and dj and not mid_free[min(i, a), min(j, b)]:
                        continue
                    nd = d + self.h * (math.sqrt(2.0) if di and dj else 1.0)
                    if nd < geo[a, b]:
                        geo[a, b] = nd
                        heapq.heappush(heap, (nd, a, b))
        return geo, tval

    def _midpoints_free(self) -> np.ndarray:
        cx = 0.5 * (self.xs[1:] + self.xs[:-1])
        cy = 0.5 * (self.ys[1:] + self.ys[:-1])
        pts = np.stack(np.meshgrid(cx, cy, indexing="ij"), axis=-1).reshape(-1, 2)
        return self.grid.is_free(pts).reshape(len(cx), len(cy))

    def route_reward(self, target: Any, safe: Any) -> Any:
        found = self._geo(target, safe)
        if found is None:
            return None
        geo, tval = found
        reached = np.isfinite(geo)
        detour = np.full(geo.shape, np.nan)
        detour[reached] = np.maximum(geo[reached] + np.minimum(tval[reached], 0.0), 0.0)
        if not np.nanmax(detour, initial=0.0) > self.h:  # the straight way: the target's value
            return None
        return WallShaped(
            target, detour, (float(self.xs[0]), float(self.ys[0]), self.h), self.grid.dims
        )

    def reachable(self, target: Any, safe: Any, starts: np.ndarray, horizon: int) -> np.ndarray:
        """Whether a route along free (and safe) cells joins each start to the target; the
        horizon is not counted (the world states no top speed). True where a start's
        position cannot be read from its state row."""
        s = np.asarray(starts, dtype=np.float64)
        s = s.reshape(len(s), -1) if s.ndim != 2 else s
        if s.shape[1] != self.obs_dim:
            if s.shape[1] < self.obs_dim or not self.rows_end_with_obs:
                return np.ones(len(s), dtype=bool)
            s = s[:, -self.obs_dim :]  # [physics or seed and steps, ..., observation]
        found = self._geo(target, safe)
        if found is None:
            return np.ones(len(s), dtype=bool)
        geo = found[0]
        a, b = self.grid.dims
        u = np.stack([(s[:, a] - self.xs[0]) / self.h, (s[:, b] - self.ys[0]) / self.h], axis=1)
        top = np.array(geo.shape) - 2
        cell = np.clip(np.floor(u).astype(np.int64), 0, top)
        i, j = cell[:, 0], cell[:, 1]
        return (
            np.isfinite(geo[i, j]) | np.isfinite(geo[i + 1, j])
            | np.isfinite(geo[i, j + 1]) | np.isfinite(geo[i + 1, j + 1])
        )  # fmt: skip


class WallShaped:
    """The route-shaped reach value of one edge on the walls' plane (module docstring)."""

    def __init__(self, target: Any, detour: np.ndarray, origin: tuple[float, float, float], dims):
        self.target = target
        self.detour = np.nan_to_num(detour, nan=0.0)
        self.valid = (~np.isnan(detour)).astype(np.float64)
        self.origin = np.array(origin[:2])
        self.h = float(origin[2])
        self.dims = tuple(dims)
        self.top = np.array(detour.shape) - 2

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        flat = obs.reshape(-1, obs.shape[-1])
        s = flat[:, list(self.dims)]
        t = np.asarray(self.target(flat), dtype=np.float64).reshape(-1)
        u = (s - self.origin) / self.h
        cell = np.clip(np.floor(u).astype(np.int64), 0, self.top)
        f = np.clip(u - cell, 0.0, 1.0)
        i, j = cell[:, 0], cell[:, 1]
        w = [
            (1 - f[:, 0]) * (1 - f[:, 1]),
            f[:, 0] * (1 - f[:, 1]),
            (1 - f[:, 0]) * f[:, 1],
            f[:, 0] * f[:, 1],
        ]
        idx = [(i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)]
        num = sum(wk * self.detour[ik] for wk, ik in zip(w, idx, strict=True))
        den = sum(wk * self.valid[ik] for wk, ik in zip(w, idx, strict=True))
        extra = np.divide(num, den, out=np.zeros_like(num), where=den > 0)
        return np.where(t > 0, t, t - extra).reshape(obs.shape[:-1])


def route(defn: Any) -> RouteOnWalls | None:
    """Route shaping on the world's walls when ``walls.route`` asks for it (None otherwise:
    on the one maze edge measured, ARS learned with the target's own value and not with the
    shaped one, docs/benchmarks.md)."""
    from dirl_cli.envs.gym_walls import shapes_route

    return RouteOnWalls(defn) if defn.walls is not None and shapes_route(defn) else None


def reachability(defn: Any) -> RouteOnWalls | None:
    """Reachability along the free cells (None: the env file declares no walls)."""
    return RouteOnWalls(defn) if defn.walls is not None else None


# ---- route lengths and waypoints on the walls' cells ----------------------------------

PROBE_STEPS = 60
"""Steps of each constant-action probe that measures the world's top speed and
acceleration on the walls' plane (:func:`motion`)."""
CLEARANCE = 0.2
"""How far (in cells of the route) a straight leg between two waypoints keeps from every
wall: a leg that grazes a corner closer than this turns there instead."""

_MOTION: dict[str, tuple[float, float] | None] = {}


def motion(defn: Any) -> tuple[float, float] | None:
    """``(v, a)``: the world's top speed (distance per step on the walls' dims) and its
    acceleration (per step, per step), measured once per process: from the world's first
    start state, each action coordinate pushed to its bound (each action, for Discrete
    actions) for :data:`PROBE_STEPS` steps; v is the largest step any probe made, a the
    largest gain of step length from one step to the next. None when nothing moved or the
    world cannot be built."""
    from dirl_cli.envs.gymnasium_env import _key

    key = _key(defn)
    if key in _MOTION:
        return _MOTION[key]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # an env's notices about steps after its end
            found = _probe(defn)
    except Exception:  # a world that cannot be probed states no route length
        found = None
    _MOTION[key] = found
    return found


def _probe(defn: Any) -> tuple[float, float] | None:
    from dirl_cli.envs.gymnasium_env import GymnasiumSim, walls_of

    dims = list(walls_of(defn).dims)
    sim = GymnasiumSim(defn, n=1)
    try:
        start = sim.initial_states(1, np.random.default_rng(0))
        pushes = []
        for k in range(sim.act_dim):
            for bound in (1.0,) if sim.discrete else (sim.act_high[k], sim.act_low[k]):
                a = np.zeros((1, sim.act_dim))
                a[0, k] = bound
                pushes.append(a)
        v = acc = 0.0
        for a in pushes:
            pos = [sim.reset(start)[0, dims]]
            for _ in range(PROBE_STEPS):
                pos.append(sim.step(a)[0, dims])
                if sim.ended[0]:
                    break
            steps = np.linalg.norm(np.diff(np.asarray(pos), axis=0), axis=1)
            if len(steps):
                v = max(v, float(steps.max()))
            if len(steps) > 1:
                acc = max(acc, float(np.diff(steps).max()))
        return (v, acc) if v > 0.0 and acc > 0.0 else None
    finally:
        sim.close()


def leg_steps(length: float, v: float, a: float) -> float:
    """Steps of a straight leg of ``length`` from rest to rest at top speed ``v`` and
    acceleration ``a``: accelerating, cruising, braking (``2 sqrt(L / a)`` when too short
    to reach ``v``)."""
    if length <= 0.0:
        return 0.0
    if length <= v * v / a:
        return 2.0 * math.sqrt(length / a)
    return length / v + v / a


class MazeRoutes(RouteOnWalls):
    """:class:`~dirl_cli.envs.abilities.RouteLength` and
    :class:`~dirl_cli.envs.abilities.EdgeAdvice` on a world's walls, besides reachability.

    The route from a start state is the shortest chain of free (and safe) cells of the
    walls' grid to a cell that holds a point of the target (:func:`~dirl_cli.envs.gym_walls.cell_route`).
    Its legs are straight runs between cell centres: from the start, the farthest centre
    along the route whose segment keeps :data:`CLEARANCE` of a cell from every wall (and
    whose leg fits the steps asked for), and so on to the target's cell. A leg's steps are
    :func:`leg_steps` at the world's measured top speed and acceleration (:func:`motion`):
    the ball stops at each turn (route lengths cut the legs from the centre of the start's
    cell, the first leg measured from the state itself). Waypoints are the atoms the env file declares as balls
    centred on the walls' two dims (``at(cx, cy)``), at the centres where legs meet."""

    def __init__(self, defn: Any):
        super().__init__(defn)
        self.side = float(min(np.diff(self.grid.xs).min(), np.diff(self.grid.ys).min()))

    # the cells
    def _cells(self, target: Any, safe: Any) -> tuple[np.ndarray, np.ndarray] | None:
        """(goal cells, usable cells), bool over the grid; None when no free point of the
        raster holds the target."""
        from dirl_cli.envs.gym_walls import cell_of

        g = self.grid
        shape = (len(g.xs) - 1, len(g.ys) - 1)
        t = self._values(target, self.pts) >= 0
        free = self.free.reshape(-1)
        i, j = cell_of(g, self.pts)
        goal = np.zeros(shape, dtype=bool)
        goal[i[t & free], j[t & free]] = True
        goal &= ~g.blocked
        if not goal.any():
            return None
        usable = ~g.blocked
        if safe is not None:
            cx = 0.5 * (g.xs[1:] + g.xs[:-1])
            cy = 0.5 * (g.ys[1:] + g.ys[:-1])
            c = np.stack(np.meshgrid(cx, cy, indexing="ij"), axis=-1).reshape(-1, 2)
            usable &= self._values(safe, c).reshape(shape) > 0
        return goal, usable | goal

    def region_starts(self, region: Any, n: int) -> np.ndarray | None:
        """Observation rows of at most ``n`` free raster points inside ``region``, evenly
        spread over them in raster order (the other coordinates 0: at rest)."""
        free = self.pts[self.free.reshape(-1)]
        inside = np.flatnonzero(self._values(region, free) > 0)
        if not len(inside):
            return None
        pick = np.linspace(0, len(inside) - 1, min(n, len(inside))).round().astype(np.int64)
        return self._obs(free[inside[np.unique(pick)]])

    def _positions(self, starts: np.ndarray) -> np.ndarray | None:
        s = np.asarray(starts, dtype=np.float64)
        s = s.reshape(len(s), -1) if s.ndim != 2 else s
        if s.shape[1] != self.obs_dim:
            if s.shape[1] < self.obs_dim or not self.rows_end_with_obs:
                return None
            s = s[:, -self.obs_dim :]
        return s[:, list(self.grid.dims)]

    def _legs(
        self, p0: np.ndarray, route: list[tuple[int, int]], steps: float, vel: tuple[float, float]
    ) -> list[tuple[float, float]]:
        """The points where the legs from ``p0`` along ``route`` end (the last: the target's
        cell centre)."""
        from dirl_cli.envs.gym_walls import cell_centre, segment_clear

        centres = [cell_centre(self.grid, i, j) for i, j in route]
        v, a = vel
        clear = CLEARANCE * self.side
        out: list[tuple[float, float]] = []
        cur, k = tuple(float(x) for x in p0), 0
        while k < len(centres) - 1 or not out:
            pick = k + 1 if k + 1 < len(centres) else k
            for m in range(len(centres) - 1, k, -1):
                far = centres[m]
                length = math.dist(cur, far)
                if leg_steps(length, v, a) > steps:
                    continue
                if (not out and m == k + 1) or segment_clear(self.grid, cur, far, clear):
                    pick = m
                    break
            out.append(centres[pick])
            cur, k = centres[pick], pick
            if k >= len(centres) - 1:
                break
        return out

    def _routes(self, target: Any, safe: Any, starts: np.ndarray):
        """Per start: (its position, its cell route or None); None when the world cannot
        tell."""
        from dirl_cli.envs.gym_walls import cell_of, cell_route

        cells = self._cells(target, safe)
        pos = self._positions(starts)
        if cells is None or pos is None:
            return None
        goal, usable = cells
        i, j = cell_of(self.grid, pos)
        memo: dict[tuple[int, int], Any] = {}
        out = []
        for p, a, b in zip(pos, i, j, strict=True):
            c = (int(a), int(b))
            if c not in memo:
                memo[c] = None if self.grid.blocked[c] else cell_route(self.grid, c, goal, usable)
            out.append((p, memo[c]))
        return out

    # RouteLength
    def route_steps(self, target: Any, safe: Any, starts: np.ndarray) -> np.ndarray | None:
        vel = motion(self.defn)
        found = self._routes(target, safe, starts)
        if vel is None or found is None:
            return None
        from dirl_cli.envs.gym_walls import cell_centre

        out = np.full(len(found), np.inf)
        legs: dict[tuple[int, int], list[tuple[float, float]]] = {}  # from a cell's centre
        for n, (p, route) in enumerate(found):
            if route is None:
                continue
            if route[0] not in legs:
                legs[route[0]] = self._legs(cell_centre(self.grid, *route[0]), route, math.inf, vel)
            pts = [tuple(p), *legs[route[0]]]  # the first leg from the state's own position
            out[n] = sum(leg_steps(math.dist(a, b), *vel) for a, b in itertools.pairwise(pts))
        return out

    def why_unreachable(self, target: Any, safe: Any, starts: np.ndarray) -> str:
        found = self._routes(target, safe, starts)
        if found is None or any(r is not None for _, r in found):
            return ""
        walls = "the walls (`walls:` in the env file)"
        if safe is not None:
            free = self._routes(target, None, starts)
            if free is not None and any(r is not None for _, r in free):
                return f"its safe set cuts every chain of free cells of {walls} to the target"
        return f"no chain of free cells of {walls} joins the start states to the target"

    def waypoints(self, target: Any, safe: Any, starts: np.ndarray, steps: int) -> list[str] | None:
        vel = motion(self.defn)
        atom = waypoint_atom(self.defn, self.grid.dims)
        found = self._routes(target, safe, starts)
        if vel is None or atom is None or found is None:
            return None
        routes = [(p, r) for p, r in found if r is not None]
        if not routes:
            return None
        p = np.mean([q for q, _ in routes], axis=0)  # the start states' mean position
        route = min((r for _, r in routes), key=len)
        legs = self._legs(p, route, float(steps), vel)
        return [atom(c) for c in legs[:-1]]

    # EdgeAdvice
    def closest(self, best: float, where: np.ndarray, finals: np.ndarray) -> str:
        a, b = self.grid.dims
        names = self._names()
        return (
            f"reached a target value of {best:.3g} at best (positive inside the region), at "
            f"{names[a]} = {float(where[a]):.2f}, {names[b]} = {float(where[b]):.2f}"
        )

    def _names(self) -> list[str]:
        from dirl_cli.envs.gymnasium_env import observation_names

        return list(observation_names(self.defn))

    def advice(self, bound: Any, edge: Any, starts: np.ndarray) -> list[str]:
        from dirl_cli.graph import Always
        from dirl_cli.spec.printer import to_text

        s = edge.safety
        parts = [
            bound.pred_fn(p) for p in ([s.pred] if isinstance(s, Always) else [s.first, s.second])
        ]
        target = bound.pred_fn(bound.graph.target(edge))

        def safe(x):  # b1 then b2: a point of either part is safe ground
            return np.max([np.asarray(f(x), dtype=np.float64) for f in parts], axis=0)

        cfg = bound.task.train
        steps = self.route_steps(target, safe, starts)
        if steps is None:
            return []
        finite = steps[np.isfinite(steps)]
        if not len(finite):
            return [f"  unreachable: {self.why_unreachable(target, safe, starts)}; change the spec"]
        need = float(finite.max())
        lines = [
            f"  reachable: its route along the maze's free cells takes ~{need:.0f} steps, "
            f"stopping at each turn (the edge's step limit: {cfg.steps_per_edge})"
        ]
        way = self.waypoints(target, safe, starts, cfg.steps_per_edge)
        if way:
            text = to_text(bound.graph.target(edge))
            lines.append(
                "  try: split the edge at the route's turns, each leg a straight run checked "
                f"on the walls: `{'; '.join([*way, text])}`"
            )
        elif waypoint_atom(self.defn, self.grid.dims) is None:
            lines.append(
                "  no atom of the env file is a ball centred on the walls' dims (e.g. `at: "
                "{params: [cx, cy], ball: {dims: [x, y], center: [cx, cy], radius: 0.4}}`), so "
                "no waypoint can be named"
            )
        from dirl_cli.envs.gym_walls import shapes_route

        if not shapes_route(self.defn):
            lines.append(
                "  try: `route: true` under `walls:` in the env file (the edge's reward then "
                "follows this route; PointMaze Medium's long edges learned with it at once, "
                "docs/benchmarks.md)"
            )
        return lines


def waypoint_atom(defn: Any, dims: tuple[int, int]) -> Any:
    """A function ``(cx, cy) -> "name(cx, cy)"`` for the env file's first atom that is a
    ball centred at its two parameters on the walls' ``dims``; None when it has none."""
    from dirl_cli.envs.gymnasium_env import observation_names

    names = list(observation_names(defn))
    for name, body in (defn.atoms or {}).items():
        if not isinstance(body, dict) or not isinstance(body.get("ball"), dict):
            continue
        params = body.get("params") or []
        ball = body["ball"]
        bd, centre = ball.get("dims"), ball.get("center")
        if not (isinstance(bd, list) and isinstance(centre, list) and len(bd) == len(centre) == 2):
            continue
        if len(params) != 2 or sorted(map(str, centre)) != sorted(map(str, params)):
            continue
        at = [names.index(d) if isinstance(d, str) and d in names else d for d in bd]
        if not all(isinstance(d, int) for d in at) or sorted(at) != sorted(dims):
            continue  # (a ball over a derived coordinate is not a waypoint on the walls' plane)
        order = [params.index(str(c)) for c in centre]  # centre slot -> parameter

        def text(c: tuple[float, float], _n=name, _at=at, _o=order) -> str:
            value = {d: c[k] for k, d in enumerate(dims)}
            args = [0.0, 0.0]
            for slot, dim in enumerate(_at):
                args[_o[slot]] = value[dim]
            return f"{_n}({_num(args[0])}, {_num(args[1])})"

        return text
    return None


def _num(x: float) -> str:
    r = round(x, 3)
    return str(int(r)) if r == int(r) else f"{r:g}"


def routes(defn: Any) -> MazeRoutes | None:
    """Route lengths, waypoints and failure advice on the walls (None: no walls)."""
    return MazeRoutes(defn) if defn.walls is not None else None
