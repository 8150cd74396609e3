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

from collections.abc import Callable

import numpy as np

from dirl_cli.core.numeric import clip_ufunc as _clip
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
    return _bfs_steps(ok, goal), tval.reshape(shape), np.array([x0[0], x1[0], h])


_BFS_CACHE: dict[bytes, np.ndarray] = {}
_BFS_CACHE_BYTES = 64 * 2**20  # at most this much of kept searches (oldest go first)


def _bfs_steps(ok: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """4-neighbour breadth-first steps from ``goal`` through ``ok`` (-1: not reached), as a
    read-only array. One wave of the search is a handful of whole-grid numpy operations,
    and the answer, a function of the two masks alone, is kept for the next edge, check
    or split that asks the same (docs/benchmarks.md, "Rooms: CPU per env step")."""
    key = repr(ok.shape).encode() + np.packbits(ok).tobytes() + np.packbits(goal).tobytes()
    steps = _BFS_CACHE.get(key)
    if steps is not None:
        return steps
    steps = np.full(ok.shape, -1, dtype=np.int64)
    steps[goal] = 0
    # padded by one blocked row and column each side, so a wave is four shifted slices
    todo = np.zeros((ok.shape[0] + 2, ok.shape[1] + 2), dtype=bool)
    front = np.zeros_like(todo)
    inner, inner_front = todo[1:-1, 1:-1], front[1:-1, 1:-1]
    np.greater(ok, goal, out=inner)  # ok and not yet reached
    inner_front[...] = goal
    d = 0
    while True:
        d += 1
        wave = front[:-2, 1:-1] | front[2:, 1:-1]
        wave |= front[1:-1, :-2]
        wave |= front[1:-1, 2:]
        wave &= inner
        if not wave.any():
            break
        inner ^= wave
        steps[wave] = d
        inner_front[...] = wave
    steps.flags.writeable = False
    kept = steps.nbytes + sum(v.nbytes for v in _BFS_CACHE.values())
    while _BFS_CACHE and kept > _BFS_CACHE_BYTES:
        kept -= _BFS_CACHE.pop(next(iter(_BFS_CACHE))).nbytes
    if steps.nbytes <= _BFS_CACHE_BYTES:
        _BFS_CACHE[key] = steps
    return steps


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


_ZERO, _ONE = np.array(0.0), np.array(1.0)  # 0-d: the same numbers as floats, faster
_TINY = np.array(np.nextafter(0.0, 1.0))  # the least positive float64 (a subnormal)


class RouteShaped:
    """The shaped reach value of one rooms edge (see the module docstring), a QuantFn."""

    def __init__(self, target, detour: np.ndarray, origin: np.ndarray):
        self.target = target
        self.detour = np.nan_to_num(detour, nan=0.0)
        self.valid = (~np.isnan(detour)).astype(np.float64)
        self.origin = origin[:2]
        self.h = float(origin[2])
        self._h = np.array(self.h)  # 0-d constants: the same numbers as floats, faster
        self._at_zero = bool((self.origin == 0.0).all() and not np.signbit(self.origin).any())
        self.top = np.array(detour.shape) - 2
        # corners[i * n1 + j] = (detour at the cell's 4 corners, valid at them), in the
        # order of the bilinear sum below: one gather per call instead of eight
        e, v = self.detour, self.valid
        quad = [e[:-1, :-1], e[1:, :-1], e[:-1, 1:], e[1:, 1:]]
        quad += [v[:-1, :-1], v[1:, :-1], v[:-1, 1:], v[1:, 1:]]
        n0, n1 = detour.shape
        corners = np.zeros((n0, n1, 2, 4))
        corners[:-1, :-1] = np.stack(quad, axis=-1).reshape(n0 - 1, n1 - 1, 2, 4)
        corners = corners.reshape(n0 * n1, 2, 4)
        # laid out (e / v, corner, cell): a gather along the last axis gives (2, 4, n),
        # every row of it contiguous (numpy's strided and broadcast forms of the same
        # products cost several times as much at batch 24)
        self._corners = np.ascontiguousarray(corners.transpose(1, 2, 0))
        self._stride = np.array([n1, 1], dtype=np.float64)
        self._top = self.top.astype(np.float64)[:, None]
        self._origin = self.origin[:, None]
        # cells whose four corners have detour 0: there the sum below is 0 and the value
        # is the target's own, bit for bit (t - 0.0 == t)
        self._flat = (corners[:, 0, :] == 0.0).all(axis=1)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        return self.given_target(obs, self.target(obs))

    def given_target(self, obs: np.ndarray, target_value: np.ndarray) -> np.ndarray:
        """The shaped value at ``obs`` whose target value is ``target_value`` (the edge env
        has it already): ``target_value`` itself where no state of the batch takes a detour
        (do not write to either). Each number goes through the same operations, in the same order,
        as ``t - (w00 e00 + w10 e10 + w01 e01 + w11 e11) / (w00 v00 + ... + w11 v11)``
        written out corner by corner, so the values are the same bits."""
        obs = np.asarray(obs, dtype=np.float64)
        s = obs.reshape(-1, obs.shape[-1])[:, :2]
        t = np.asarray(target_value, dtype=np.float64).reshape(-1)
        n = len(t)
        # (s - origin) / h, one row per axis; s - 0.0 is s itself, bit for bit, so an
        # origin of 0 skips it
        u = np.empty((2, n))
        np.divide(s.T if self._at_zero else s.T - self._origin, self._h, out=u)
        # whole numbers (fmax/fmin: a NaN coordinate goes to cell 0, as a clipped cast did)
        cell = np.floor(u)
        np.fmax(cell, _ZERO, out=cell)
        np.fmin(cell, self._top, out=cell)
        index = self._stride.dot(cell).astype(np.int64)  # whole numbers: exact in float64
        flat = self._flat.take(index)
        inside = np.greater(t, _ZERO)
        flat |= inside
        if np.count_nonzero(flat) == len(flat):  # no detour anywhere in the batch
            shape = obs.shape[:-1]
            if isinstance(target_value, np.ndarray) and target_value.shape == shape:
                return target_value  # the caller's own array: it knows the value already
            return t.reshape(shape).copy()
        gf = np.empty((2, 2, n))  # [axis, (1 - f, f)]
        f = gf[:, 1]
        np.subtract(u, cell, out=f)
        _clip(f, _ZERO, _ONE, out=f)  # one call: the same numbers as maximum then minimum
        np.subtract(_ONE, f, out=gf[:, 0])
        # (1 - f1, f1) x (1 - f0, f0): the products (1 - f0)(1 - f1), f0 (1 - f1),
        # (1 - f0) f1, f0 f1 (each one multiplication, the same bits either way round): w00,
        # w10, w01, w11
        w = np.multiply(gf[1, :, None], gf[0, None, :]).reshape(4, n)
        prod = self._corners.take(index, axis=2)  # (e / v, corner, n)
        prod *= w
        total = prod[:, 0] + prod[:, 1]
        total += prod[:, 2]
        total += prod[:, 3]
        num, den = total[0], total[1]
        # den == +0.0 only where every corner with weight is blocked, and there num == +0.0
        # (weights and detours are >= +0.0): 0.0, as a masked divide gives, but cheaper:
        # den > 0 is at least the least subnormal, so the maximum changes only den == 0
        extra = num / np.maximum(den, _TINY)
        out = t - extra  # and t itself inside the target: np.where's choice, in place
        np.copyto(out, t, where=inside)
        return out.reshape(obs.shape[:-1])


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


def route_lengths(
    world: RoomsWorld,
    target: Callable[[np.ndarray], np.ndarray],
    safe: Callable[[np.ndarray], np.ndarray] | None,
    states: np.ndarray,
    h: float = STEP,
) -> np.ndarray | None:
    """Float (n,): the L1 length of the shortest free, safe staircase from each state to the
    target (through a grid corner of its cell: the corner's route plus the L1 way to it;
    inf where no corner's route reaches the target); None where the grid cannot tell (the
    world is not aligned with it, or no free grid point lies in the target)."""
    s = np.asarray(states, dtype=np.float64).reshape(-1, 2)
    found = _route_steps(world, target, safe, h) if aligned(world, h) else None
    if found is None:
        return None
    steps, _, origin = found
    top = np.array(steps.shape) - 2
    cell = np.clip(np.floor((s - origin[:2]) / h).astype(np.int64), 0, top)
    best = np.full(len(s), np.inf)
    for di in (0, 1):
        for dj in (0, 1):
            i, j = cell[:, 0] + di, cell[:, 1] + dj
            corner = origin[:2] + h * np.stack([i, j], axis=1)
            k = steps[i, j]
            length = np.where(k >= 0, k * h + np.abs(s - corner).sum(axis=1), np.inf)
            best = np.minimum(best, length)
    return best
