"""How far a rooms edge's target is along its route, and why an edge cannot be done: the
rooms world's :class:`~dirl_cli.envs.abilities.RouteLength`.

The route is the grid route of :mod:`dirl_cli.envs.rooms.route` (free, safe points ``h``
apart, 4-neighbour steps): its L1 length from a state, over the largest move (1 per step
along an axis), is the steps a rollout following it at full speed takes. Where no route
exists the reason is said in the world's words: the start states break the edge's safety
(they lie in a box it must avoid), the start room is sealed, or every way out of the rooms
the start reaches goes through a closed door (named), or the safe set's boxes cut the way.
Subgoals that split a long route are rooms on a shortest route of open doors whose centre
boxes lie inside the safe set, each leg checked on the same route lengths.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

from dirl_cli.envs.edge import ROUTE_FIT
from dirl_cli.envs.rooms.route import STEP, _grid, aligned, route_lengths
from dirl_cli.envs.rooms.sim import MAX_STEP

Room = tuple[int, int]


def _values(fn, pts: np.ndarray) -> np.ndarray:
    return np.asarray(fn(pts), dtype=np.float64).reshape(-1)


def _grid_points(world: Any) -> np.ndarray:
    x0, x1 = _grid(world, STEP)
    pts = np.stack(np.meshgrid(x0, x1, indexing="ij"), axis=-1).reshape(-1, 2)
    return pts[world.is_free(pts)]


def _rooms_of(world: Any, pts: np.ndarray) -> set[Room]:
    return {(int(r), int(c)) for r, c in world.room_of(pts) if r >= 0}


def _open_neighbours(world: Any) -> dict[Room, list[Room]]:
    adj: dict[Room, list[Room]] = {r: [] for r in world.rooms()}
    for a, b, is_open in world.doors():
        if is_open:
            adj[a].append(b)
            adj[b].append(a)
    return adj


def _door_text(a: Room, b: Room) -> str:
    return f"{a}-{b}"


def box_points(world: Any, room: Room, n: int = 5) -> np.ndarray:
    """An n x n grid of points inside the centre box of ``room`` (a subgoal's start states)."""
    lo, hi = world.centre_box(room)
    g = np.linspace(0.05, 0.95, n)
    return lo + (hi - lo) * np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)


class RoomsRoutes:
    """The rooms world's :class:`~dirl_cli.envs.abilities.RouteLength`."""

    def __init__(self, world: Any):
        self.world = world

    def route_steps(self, target, safe, starts: np.ndarray) -> np.ndarray | None:
        lengths = route_lengths(self.world, target, safe, starts)
        return None if lengths is None else lengths / MAX_STEP

    def why_unreachable(self, target, safe, starts: np.ndarray) -> str:
        w = self.world
        s = np.asarray(starts, dtype=np.float64).reshape(-1, 2)
        if not aligned(w):
            return ""
        steps = self.route_steps(target, safe, s)
        if steps is None or np.isfinite(steps).any():
            return ""
        if safe is not None and not (_values(safe, s) > 0).any():
            return "every start state breaks the edge's safety (it starts inside a box the edge must stay out of)"
        pts = _grid_points(w)
        goal = _rooms_of(w, pts[_values(target, pts) >= 0])
        src = _rooms_of(w, s)
        adj = _open_neighbours(w)
        seen, todo = set(src), deque(sorted(src))
        while todo:
            u = todo.popleft()
            for v in adj[u]:
                if v not in seen:
                    seen.add(v)
                    todo.append(v)
        where = ", ".join(str(r) for r in sorted(goal)) or "the target"
        if goal and not goal & seen:
            closed = sorted(
                (a, b)
                for a, b, is_open in w.doors()
                if not is_open and ((a in seen) != (b in seen))
            )
            doors = ", ".join(_door_text(a, b) for a, b in closed)
            if len(seen) == 1:
                (room,) = seen
                return (f"the start room {room} is sealed: its doors {doors} are closed, so room "
                        f"{where} cannot be reached")  # fmt: skip
            return (f"no route of open doors leads to room {where}: every door out of the "
                    f"{len(seen)} rooms the start reaches is closed ({doors})")  # fmt: skip
        return (
            f"the edge's safe set cuts every route of open doors to room {where} (its boxes "
            "lie across the way)"
        )

    def waypoints(self, target, safe, starts: np.ndarray, steps: int) -> list[str] | None:
        w = self.world
        s = np.asarray(starts, dtype=np.float64).reshape(-1, 2)
        if not aligned(w):
            return None
        pts = _grid_points(w)
        goal = _rooms_of(w, pts[_values(target, pts) >= 0])
        src = _rooms_of(w, s)
        if not goal or not src:
            return None
        limit = ROUTE_FIT * steps
        adj = _open_neighbours(w)
        # rooms on shortest routes of open doors, in order from the start
        prev: dict[Room, Room | None] = {r: None for r in sorted(src)}
        todo = deque(prev)
        while todo:
            u = todo.popleft()
            for v in sorted(adj[u]):
                if v not in prev:
                    prev[v] = u
                    todo.append(v)
        ends = [g for g in sorted(goal) if g in prev]
        if not ends:
            return None
        route: list[Room] = []
        r: Room | None = min(ends, key=lambda g: self._doors(prev, g))
        while r is not None:
            route.append(r)
            r = prev[r]
        route.reverse()
        out: list[str] = []
        here = s
        i = 0
        while True:
            need = self.route_steps(target, safe, here)
            if need is not None and np.isfinite(need).all() and need.max() <= limit:
                return out
            best = None
            for j in range(len(route) - 2, i, -1):  # the farthest room one leg reaches
                room = route[j]
                box = box_points(w, room)
                if safe is not None and not (_values(safe, box) > 0).all():
                    continue  # a subgoal never lies where the edge's safety forbids
                leg = self.route_steps(_reach_box(w, room), safe, here)
                if leg is not None and np.isfinite(leg).all() and leg.max() <= limit:
                    best = j
                    break
            if best is None:
                return None
            room = route[best]
            out.append(f"reach({room[0]}, {room[1]})")
            here, i = box_points(w, room), best

    @staticmethod
    def _doors(prev: dict, room: Room) -> int:
        n = 0
        while prev[room] is not None:
            room, n = prev[room], n + 1
        return n


def _reach_box(world: Any, room: Room):
    """The value of ``reach(room)``: positive inside the open centre box (L1 margin)."""
    lo, hi = world.centre_box(room)

    def value(x):
        x = np.asarray(x, dtype=np.float64)[..., :2]
        return np.minimum(x - lo, hi - x).min(axis=-1)

    return value
