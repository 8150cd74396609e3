"""A rooms edge's reach reward that follows the route: the target value minus the detour.

The reach reward of an edge (:mod:`dirl_cli.envs.edge`) is the target predicate's value,
for a rooms box minus the L1 distance to the box outside it. Where the way to the box is
not a monotone staircase (the target lies round a corner, through two doors that turn,
or behind the edge's own obstacle) that value has its best outside the target, in the
corner of the room nearest to it, away from every door, and ARS stays there.

The world knows its doors and the edge knows its safe set, so the way round is computed
once per edge: on the grid of points ``h`` apart, a 4-neighbour breadth-first search
from the closed target region through the points that are free (in a room or an open
door's corridor) and safe gives each point's L1 length of the shortest free, safe
staircase to the target, ``geo``. The *detour* of a grid point is ``geo + target`` (>= 0,
the extra length over the straight L1 distance), and the shaped value at a state s is

    target(s)                    inside the target (target(s) > 0),
    target(s) - detour(s)        elsewhere, detour bilinear between the grid points

(grid points that are blocked or cannot reach the target do not count; a cell with none
left has detour 0). Where the straight staircase is free the detour is exactly 0 (sums
of ``h`` on a grid that holds the boxes' corners), so the reward there is bit for bit the
target value: an edge that needs no detour learns exactly as before. The shaped value
has no maximum away from the target on free, safe ground: every point has a neighbour
one step ``h`` closer along the route.

Success is still judged by the target predicate alone; only the reward changes.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import numpy as np

from dirl_cli.envs.rooms.sim import RoomsWorld

STEP = 0.5
"""Grid spacing h: a divisor of the default room, wall and door coordinates, so the
grid holds every box corner."""


def _grid(world: RoomsWorld, h: float) -> tuple[np.ndarray, np.ndarray]:
    n0 = int(np.floor((world.high[0] - world.low[0]) / h + 1e-9)) + 1
    n1 = int(np.floor((world.high[1] - world.low[1]) / h + 1e-9)) + 1
    return world.low[0] + h * np.arange(n0), world.low[1] + h * np.arange(n1)


def aligned(world: RoomsWorld, h: float = STEP) -> bool:
    """The grid of spacing ``h`` holds every room, wall and door coordinate (then it sees
    every door and box exactly)."""
    vals = (world.room_size, world.wall, *world.door)
    return all(abs(v / h - round(v / h)) < 1e-9 for v in vals)


def _route_steps(world: RoomsWorld, target, safe, h: float):
    """Grid steps from every grid point to the closed target region through free, safe
    grid points (-1: cut off), the target's values there, and the grid's axes; None when
    no free grid point lies in the target region."""
    x0, x1 = _grid(world, h)
    pts = np.stack(np.meshgrid(x0, x1, indexing="ij"), axis=-1).reshape(-1, 2)
    free = world.is_free(pts)
    ok = free.copy()
    if safe is not None:
        ok &= np.asarray(safe(pts), dtype=np.float64) > 0
    tval = np.asarray(target(pts), dtype=np.float64)
    ok |= free & (tval >= 0)  # the closed target region itself
    shape = (len(x0), len(x1))
    ok = ok.reshape(shape)
    goal = (tval >= 0).reshape(shape) & ok
    if not goal.any():
        return None
    steps = np.full(shape, -1, dtype=np.int64)
    todo = deque(zip(*np.nonzero(goal), strict=True))
    steps[goal] = 0
    n0, n1 = shape
    while todo:
        i, j = todo.popleft()
        d = steps[i, j] + 1
        for a, b in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
            if 0 <= a < n0 and 0 <= b < n1 and ok[a, b] and steps[a, b] < 0:
                steps[a, b] = d
                todo.append((a, b))
    return steps, tval.reshape(shape), np.array([x0[0], x1[0], h])


def detour_field(
    world: RoomsWorld,
    target: Callable[[np.ndarray], np.ndarray],
    safe: Callable[[np.ndarray], np.ndarray] | None,
    h: float = STEP,
) -> tuple[np.ndarray, np.ndarray] | None:
    """(detour per grid point (n0, n1), NaN where blocked or cut off; (origin0, origin1, h)),
    or None when no point needs a detour (the shaped value is then the target's)."""
    found = _route_steps(world, target, safe, h)
    if found is None:
        return None
    steps, tgrid, origin = found
    reached = steps >= 0
    detour = np.full(steps.shape, np.nan)
    # geo + target, the extra length: exactly 0 where the straight staircase is free
    detour[reached] = np.maximum(steps[reached] * h + np.minimum(tgrid[reached], 0.0), 0.0)
    if not np.nanmax(detour, initial=0.0) > 0:
        return None
    return detour, origin


def reachable(
    world: RoomsWorld,
    target: Callable[[np.ndarray], np.ndarray],
    safe: Callable[[np.ndarray], np.ndarray] | None,
    states: np.ndarray,
    max_length: float | None = None,
    h: float = STEP,
) -> np.ndarray:
    """Bool (n,): the grid route reaches the target from a grid corner of each state's cell,
    in an L1 length of at most ``max_length`` (plus one cell) when given (all True when the
    target holds no grid point: the grid cannot tell)."""
    s = np.asarray(states, dtype=np.float64).reshape(-1, 2)
    found = _route_steps(world, target, safe, h) if aligned(world, h) else None
    if found is None:
        return np.ones(len(s), dtype=bool)
    steps, _, origin = found
    if max_length is not None:
        steps = np.where(steps * h <= max_length + 2 * h, steps, -1)
    top = np.array(steps.shape) - 2
    cell = np.clip(np.floor((s - origin[:2]) / h).astype(np.int64), 0, top)
    i, j = cell[:, 0], cell[:, 1]
    return (
        (steps[i, j] >= 0)
        | (steps[i + 1, j] >= 0)
        | (steps[i, j + 1] >= 0)
        | (steps[i + 1, j + 1] >= 0)
    )


class RouteShaped:
    """The shaped reach value of one rooms edge (see the module docstring), a QuantFn."""

    def __init__(self, target, detour: np.ndarray, origin: np.ndarray):
        self.target = target
        self.detour = np.nan_to_num(detour, nan=0.0)
        self.valid = (~np.isnan(detour)).astype(np.float64)
        self.origin = origin[:2]
        self.h = float(origin[2])
        self.top = np.array(detour.shape) - 2

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        s = obs.reshape(-1, obs.shape[-1])[:, :2]
        t = np.asarray(self.target(obs), dtype=np.float64).reshape(-1)
        u = (s - self.origin) / self.h
        cell = np.clip(np.floor(u).astype(np.int64), 0, self.top)
        f = np.clip(u - cell, 0.0, 1.0)
        i, j = cell[:, 0], cell[:, 1]
        w00 = (1 - f[:, 0]) * (1 - f[:, 1])
        w10 = f[:, 0] * (1 - f[:, 1])
        w01 = (1 - f[:, 0]) * f[:, 1]
        w11 = f[:, 0] * f[:, 1]
        e, v = self.detour, self.valid
        num = w00 * e[i, j] + w10 * e[i + 1, j] + w01 * e[i, j + 1] + w11 * e[i + 1, j + 1]
        den = w00 * v[i, j] + w10 * v[i + 1, j] + w01 * v[i, j + 1] + w11 * v[i + 1, j + 1]
        extra = np.divide(num, den, out=np.zeros_like(num), where=den > 0)
        out = np.where(t > 0, t, t - extra)
        return out.reshape(np.shape(obs)[:-1])


def route_shaped(
    world: RoomsWorld,
    target: Callable[[np.ndarray], np.ndarray],
    safe: Callable[[np.ndarray], np.ndarray] | None,
) -> RouteShaped | None:
    """The route-shaped reach value of an edge with this target and safe set, or None when
    it equals the target's value everywhere (no detour anywhere)."""
    field = detour_field(world, target, safe)
    if field is None:
        return None
    return RouteShaped(target, *field)
