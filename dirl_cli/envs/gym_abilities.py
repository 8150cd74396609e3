"""The world abilities a `kind: gymnasium` env file gives (:mod:`dirl_cli.envs.abilities`).

* every gymnasium world: :class:`~dirl_cli.envs.abilities.RegionEmptiness` from the observation space's bounds (and
  the walls, when declared), :class:`~dirl_cli.envs.abilities.TimeScale` from the registered id's own time limit or
  the env file's ``TimeLimit``;
* a world with ``walls:`` (:mod:`dirl_cli.envs.gym_walls`): :class:`~dirl_cli.envs.abilities.Reachability` along
  the free cells of the walls' plane, and :class:`~dirl_cli.envs.abilities.RouteShaping` there when ``walls.route:
  true`` (off by default: measured once, on a U-maze edge, it learned slower).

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
import math
from typing import Any

import numpy as np

__all__ = [
    "Emptiness",
    "RouteOnWalls",
    "WorldTime",
    "emptiness",
    "reachability",
    "route",
    "time_scale",
]

MAX_RASTER = 200_000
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
    try:
        import gymnasium as gym

        if ":" in env_id:
            from dirl_cli.envs import wrappers as yw

            mod = env_id.partition(":")[0]
            if mod in yw.PLUGINS:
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

    def _geo(self, target, safe) -> tuple[np.ndarray, np.ndarray] | None:
        shape = self.free.shape
        o = self._obs(self.pts)
        tval = np.asarray(target(o), dtype=np.float64).reshape(shape)
        ok = self.free.copy()
        if safe is not None:
            ok &= np.asarray(safe(o), dtype=np.float64).reshape(shape) > 0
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
