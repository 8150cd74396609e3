"""The rooms world (paper, appendix "Case Study: Rooms Environment"), numpy only.

Geometry, in the default sizes (room 8, wall 2, door span [3, 5], so the period is 10):
room ``(r, c)`` is the closed square ``[10r, 10r+8] x [10c, 10c+8]``; the state is
``s = (s0, s1)`` with ``s0`` along the rows (row 0 is the bottom row of the paper's
figures) and ``s1`` along the columns. Between two rooms lies a wall band, the open
interval ``(10r+8, 10r+10)`` along one axis. A door is the closed corridor of that band
on the door span: between ``(r, c)`` and ``(r+1, c)`` it is
``[10r+8, 10r+10] x [10c+3, 10c+5]``, between ``(r, c)`` and ``(r, c+1)`` it is
``[10r+3, 10r+5] x [10c+8, 10c+10]``. The free space is the union of the rooms and the
corridors of the open doors; everything else (walls, closed doors, outside the grid) is
blocked.

Dynamics: an action ``a`` in ``[-1, 1]^2`` (clipped) moves ``s`` to
``s + (v cos theta, v sin theta)`` with ``v = a0`` and ``theta = a1 * pi/2``. The move
happens when the whole straight segment from ``s`` to ``s'`` lies in the free space;
otherwise the state stays where it was. This is decided exactly, without sampling points
along the segment: rooms and corridors are convex boxes, and since a step is at most 1
long while walls, rooms and the gaps between two corridors are longer than 1 (checked
when the world is built), a segment between two free points meets at most one boundary
between a room and a corridor. The segment is free exactly when that crossing lies on
the closed door span.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence

import numpy as np

from dirl_cli.core.numeric import clip_ufunc as _clip
from dirl_cli.envs.rooms.envdef import RoomsEnvDef

Room = tuple[int, int]
Box = tuple[np.ndarray, np.ndarray]  # (low, high), each of shape (2,)

MAX_STEP = 1.0
"""Length of the longest move (speed ``|a0| <= 1``)."""

_ONE, _MINUS_ONE, _HALF_PI = np.array(1.0), np.array(-1.0), np.array(np.pi / 2)


def _room(x: Sequence[int]) -> Room:
    r, c = x
    return int(r), int(c)


def centre_box(envdef: RoomsEnvDef, room: Sequence[int]) -> Box:
    """The 2 x 2 centre box of ``room``: its corner plus ``room_size/2 -/+ 1`` per axis.

    In the default geometry that is ``[10r+3, 10r+5] x [10c+3, 10c+5]``. Pure geometry:
    the room is not checked against the grid.
    """
    low, high = envdef.centre_box(_room(room))
    return np.array(low, dtype=np.float64), np.array(high, dtype=np.float64)


def envdef_errors(envdef: RoomsEnvDef) -> list[str]:
    """What is wrong with a rooms definition, as messages (empty when it is fine).

    Checks the grid, the start room, the obstacles, that every blocked door joins two
    adjacent rooms of the grid, and the geometry limits the exact collision test relies
    on (walls, rooms and the gaps between doors longer than a step).
    """
    try:
        rows, cols = (int(x) for x in envdef.grid)
    except (TypeError, ValueError):
        return [f"grid must be [rows, cols], got {envdef.grid!r}"]
    if rows < 1 or cols < 1:
        return [f"grid must have at least one row and one column, got {rows} x {cols}"]
    return _layout_errors(envdef, rows, cols) + _geometry_errors(envdef)


def _layout_errors(envdef: RoomsEnvDef, rows: int, cols: int) -> list[str]:
    errors: list[str] = []

    def outside(where: str, room: Sequence[int]) -> None:
        r, c = _room(room)
        if not (0 <= r < rows and 0 <= c < cols):
            errors.append(f"{where}: room ({r}, {c}) is outside the {rows} x {cols} grid")

    outside("start_room", envdef.start_room)
    for room in envdef.obstacles:
        outside("obstacles", room)
    for pair in envdef.blocked_doors:
        a, b = _room(pair[0]), _room(pair[1])
        outside("blocked_doors", a)
        outside("blocked_doors", b)
        if abs(a[0] - b[0]) + abs(a[1] - b[1]) != 1:
            errors.append(f"blocked_doors: rooms {a} and {b} are not adjacent")
    return errors


def _geometry_errors(envdef: RoomsEnvDef) -> list[str]:
    errors: list[str] = []
    size, wall = float(envdef.room_size), float(envdef.wall)
    d0, d1 = (float(x) for x in envdef.door)
    if not size >= 2.0:
        errors.append(f"room_size must be at least 2 (the centre box is 2 x 2), got {size:g}")
    if not wall > MAX_STEP:
        errors.append(f"wall must be thicker than a step ({MAX_STEP:g}), got {wall:g}")
    if not 0.0 <= d0 < d1 <= size:
        errors.append(
            f"door must be [low, high] with 0 <= low < high <= room_size, got [{d0:g}, {d1:g}]"
        )
    elif not math.sqrt(2.0) * min(d0, size - d1) > MAX_STEP:
        errors.append(
            f"door [{d0:g}, {d1:g}] is too close to a room corner: the doors of a room must be"
            f" more than a step ({MAX_STEP:g}) apart"
        )
    return errors


class RoomsWorld:
    """Geometry and vectorised dynamics of one rooms layout.

    Args:
        envdef: The layout. Raises ``ValueError`` when :func:`envdef_errors` finds a problem.
    """

    def __init__(self, envdef: RoomsEnvDef):
        errors = envdef_errors(envdef)
        if errors:
            raise ValueError("invalid rooms definition: " + "; ".join(errors))
        self.envdef = envdef
        self.rows, self.cols = (int(x) for x in envdef.grid)
        self.room_size = float(envdef.room_size)
        self.wall = float(envdef.wall)
        self.period = self.room_size + self.wall
        self.door = (float(envdef.door[0]), float(envdef.door[1]))
        self.start_room = _room(envdef.start_room)
        # _up[r, c]: the door between (r, c) and (r+1, c) is open; _right[r, c]: between
        # (r, c) and (r, c+1). The last row / column has no such door (False).
        self._up = np.zeros((self.rows, self.cols), dtype=bool)
        self._up[:-1, :] = True
        self._right = np.zeros((self.rows, self.cols), dtype=bool)
        self._right[:, :-1] = True
        for pair in envdef.blocked_doors:
            a, b = sorted((_room(pair[0]), _room(pair[1])))
            (self._up if a[1] == b[1] else self._right)[a] = False
        self.low = np.zeros(2)
        """Lower corner of the grid (the bottom-left corner of room (0, 0))."""
        self.high = np.array([self.rows, self.cols], dtype=np.float64) * self.period - self.wall
        """Upper corner of the grid (the top-right corner of the last room)."""
        self.start_low, self.start_high = centre_box(envdef, self.start_room)
        self._build_tables()

    # ---- geometry -------------------------------------------------------------------

    def in_grid(self, room: Sequence[int]) -> bool:
        r, c = _room(room)
        return 0 <= r < self.rows and 0 <= c < self.cols

    def rooms(self) -> Iterator[Room]:
        """Every room, row by row from the bottom."""
        for r in range(self.rows):
            for c in range(self.cols):
                yield (r, c)

    def room_box(self, room: Sequence[int]) -> Box:
        """The closed free square of ``room``: ``[10r, 10r+8] x [10c, 10c+8]`` by default."""
        low = self.period * np.asarray(_room(room), dtype=np.float64)
        return low, low + self.room_size

    def centre_box(self, room: Sequence[int]) -> Box:
        """The 2 x 2 centre box of ``room`` (see :func:`centre_box`)."""
        return centre_box(self.envdef, room)

    def _door_key(self, a: Sequence[int], b: Sequence[int]) -> tuple[bool, Room]:
        a, b = sorted((_room(a), _room(b)))
        if not (self.in_grid(a) and self.in_grid(b)):
            grid = f"{self.rows} x {self.cols}"
            raise ValueError(f"rooms {a} and {b} are not both in the {grid} grid")
        if b == (a[0] + 1, a[1]):
            return True, a
        if b == (a[0], a[1] + 1):
            return False, a
        raise ValueError(f"rooms {a} and {b} are not adjacent")

    def door_open(self, a: Sequence[int], b: Sequence[int]) -> bool:
        """Whether the door between adjacent rooms ``a`` and ``b`` (either order) is open."""
        vertical, low = self._door_key(a, b)
        return bool((self._up if vertical else self._right)[low])

    def door_box(self, a: Sequence[int], b: Sequence[int]) -> Box:
        """The corridor of the door between adjacent rooms ``a`` and ``b``, open or not."""
        vertical, (r, c) = self._door_key(a, b)
        p, d0, d1 = self.period, *self.door
        if vertical:  # across the wall band above row r
            low = np.array([p * r + self.room_size, p * c + d0])
            high = np.array([p * (r + 1), p * c + d1])
        else:
            low = np.array([p * r + d0, p * c + self.room_size])
            high = np.array([p * r + d1, p * (c + 1)])
        return low, high

    def doors(self) -> Iterator[tuple[Room, Room, bool]]:
        """Every door of the grid as ``(room, neighbour, is_open)``, lower room first."""
        for r, c in self.rooms():
            if r + 1 < self.rows:
                yield (r, c), (r + 1, c), bool(self._up[r, c])
            if c + 1 < self.cols:
                yield (r, c), (r, c + 1), bool(self._right[r, c])

    # ---- vectorised point and segment tests -----------------------------------------
    #
    # Along each axis a coordinate x falls in one of the intervals cut by the breakpoints
    # p*k, p*k + d0, (p*k + d1)+, (p*k + room)+ for k = 0 .. max(rows, cols) - 1, where
    # y+ is the next float above y (so d1 and room_size stay inside their closed
    # intervals). ``searchsorted(..., side="right")`` gives its index j: 0 below the grid,
    # else j - 1 = 4k + m with m = 0 (room band, below the door span), 1 (on the door
    # span), 2 (above it), 3 (the open wall band above band k, or past the grid). Small
    # tables indexed by j then answer everything exactly, with two numpy calls per point.

    def _build_tables(self) -> None:
        p, size, (d0, d1) = self.period, self.room_size, self.door
        bands = max(self.rows, self.cols)
        k = np.arange(bands, dtype=np.float64) * p
        inf = np.inf
        self._breaks = np.stack(
            [k, k + d0, np.nextafter(k + d1, inf), np.nextafter(k + size, inf)], axis=1
        ).ravel()
        j = np.arange(4 * bands + 1)
        band, m = np.divmod(j - 1, 4)
        valid = j > 0
        self._wall_j = valid & (m == 3)
        # For a wall-band j: its bottom edge (the top of the room below) at 2j, its top edge
        # (the bottom of the room above) at 2j + 1.
        self._edges_j = np.stack([p * band + size, p * (band + 1)], axis=1).ravel()
        self._span_lo_j = p * band + d0  # for a room-band j: its door span
        self._span_hi_j = p * band + d1
        # free_j[j0, j1]: the point is in a room or in an open door's corridor.
        r, c = band[:, None], band[None, :]
        m0, m1 = m[:, None], m[None, :]
        inside = valid[:, None] & valid[None, :] & (r < self.rows) & (c < self.cols)
        rr, cc = np.where(inside, r, 0), np.where(inside, c, 0)
        free = (m0 < 3) & (m1 < 3)
        free |= (m0 == 3) & (m1 == 1) & self._up[rr, cc]
        free |= (m0 == 1) & (m1 == 3) & self._right[rr, cc]
        self._free_flat = (free & inside).ravel()
        self._stride = np.array([len(j), 1])  # (j0, j1) -> index into _free_flat
        self._build_pair_tables()

    def _index(self, s: np.ndarray) -> np.ndarray:
        """Interval index j of each coordinate of the points s (n, 2), shape (n, 2)."""
        return self._breaks.searchsorted(s.ravel(), "right").reshape(s.shape)

    def _free(self, j: np.ndarray) -> np.ndarray:
        return self._free_flat.take(j @ self._stride)

    def is_free(self, states: np.ndarray) -> np.ndarray:
        """Bool (n,): the points (n, 2) lie in a room or an open door's corridor."""
        s = np.asarray(states, dtype=np.float64).reshape(-1, 2)
        return self._free(self._index(s))

    def room_of(self, states: np.ndarray) -> np.ndarray:
        """Int (n, 2): the room holding each point, or (-1, -1) outside every room."""
        s = np.asarray(states, dtype=np.float64).reshape(-1, 2)
        j = self._index(s)
        band, m = np.divmod(j - 1, 4)
        in_room = self._free(j) & (m < 3).all(axis=1)
        return np.where(in_room[:, None], band, -1).astype(np.int64)

    def _build_pair_tables(self) -> None:
        """Tables of a segment along one axis, indexed by ``js * L + jt`` (the interval
        indices of its ends, L intervals): whether it crosses a room edge (one end in a room
        band, the other in a wall band), the line it crosses (the wall end's band edge: the
        bottom one when the room end lies below, else the top one; ends in different
        intervals are ordered as their indices, so ``t > s`` is ``jt > js``), and what its
        length along the axis is divided by: the length itself where it crosses (added 0.0:
        the same number, never 0 there), 3.0 added elsewhere (|length| <= a step + rounding,
        so never 0; the ratio is not used there). The span table gives a start's door span
        by its index times L, as the start's indices are kept (:meth:`_move`)."""
        L = len(self._wall_j)
        a, b = np.divmod(np.arange(L * L), L)
        ws, wt = self._wall_j[a], self._wall_j[b]
        cross = ws != wt
        wall = np.where(ws, a, b) * 2 + ((b > a) == ws)
        self._cross_pair = cross
        self._line_pair = np.where(cross, self._edges_j.take(wall), 0.0)
        self._fill_pair = np.where(cross, 0.0, 3.0)
        self._span_lo_L, self._span_hi_L = np.zeros(L * L), np.zeros(L * L)
        self._span_lo_L[np.arange(L) * L] = self._span_lo_j
        self._span_hi_L[np.arange(L) * L] = self._span_hi_j
        self._L = np.array(L)  # 0-d: multiplies an index array without converting a scalar

    def _move(
        self,
        s: np.ndarray,
        actions: np.ndarray,
        jsL: np.ndarray | None = None,
        active: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The step of :meth:`step_batch` with the states laid out one row per axis,
        ``s`` (2, n), and the interval indices of the result times L (the pair tables'
        stride), also (2, n). ``jsL`` (those of ``s``, known free) saves recomputing them;
        rows outside ``active`` stay. In this layout every operation runs along contiguous
        rows and the other axis is the rows reversed (a reversed or strided column of an
        (n, 2) array costs numpy more per call at batch 24).

        The same numbers and decisions as the plain test (tests/envs/test_rooms_speed.py
        checks it): a segment between free points is blocked where it crosses a room edge
        (along axis k) at a point whose other coordinate, ``s_o + (line - s_k) d_o / d_k``,
        lies off the closed door span of the start's band along the other axis."""
        # clip (one ufunc: the same numbers as maximum then minimum, NaN included)
        a = _clip(np.asarray(actions, dtype=np.float64), _MINUS_ONE, _ONE)
        theta = np.multiply(a[:, 1], _HALF_PI)
        # (v cos theta, v sin theta) + s: both products in one call
        t = np.empty_like(s)
        np.cos(theta, out=t[0])
        np.sin(theta, out=t[1])
        np.multiply(t, a[:, 0], out=t)
        t += s
        jt = self._breaks.searchsorted(t.ravel(), "right").reshape(t.shape)
        jtL = np.multiply(jt, self._L)
        ok = self._free_flat.take(np.add(jtL[0], jt[1]))
        if jsL is None:
            js = self._breaks.searchsorted(s.ravel(), "right").reshape(s.shape)
            jsL = np.multiply(js, self._L)
            ok &= self._free_flat.take(np.add(jsL[0], js[1]))
        if active is not None:
            ok &= active
        pair = np.add(jsL, jt)
        cross = self._cross_pair.take(pair)
        if np.count_nonzero(cross):  # else every segment stays in one room or one corridor
            d = t - s
            ratio = np.divide(d[::-1], np.add(d, self._fill_pair.take(pair)))
            # row k: the other coordinate where the segment meets axis k's line
            x = self._line_pair.take(pair)
            x -= s
            x *= ratio
            x += s[::-1]
            other = jsL[::-1]  # the start's band along the other axis, times L
            inside = np.greater_equal(x, self._span_lo_L.take(other))
            inside &= np.less_equal(x, self._span_hi_L.take(other))
            outside = np.greater(cross, inside, out=inside)  # crossed, off the span
            np.greater(ok, outside[0], out=ok)  # ok and not blocked
            np.greater(ok, outside[1], out=ok)
        # t and jtL are this call's own arrays: the rows that stay get s and jsL back (one
        # copyto each costs a quarter of a broadcast np.where at batch 60)
        stay = ~ok
        np.copyto(t, s, where=stay)
        np.copyto(jtL, jsL, where=stay)
        return t, jtL

    def step_batch(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """One step of every row: states (n, 2), actions (n, 2) -> next states (n, 2).

        Actions are clipped to ``[-1, 1]``. A move that would leave the grid, end in a wall
        or cross one outside an open door leaves the row's state unchanged (as does every
        move from a point that is not free).
        """
        s = np.asarray(states, dtype=np.float64).reshape(-1, 2)
        return self._move(np.ascontiguousarray(s.T), np.asarray(actions).reshape(-1, 2))[0].T.copy()

    def sample_initial(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` states drawn uniformly from the start room's centre box, shape (n, 2)."""
        return rng.uniform(self.start_low, self.start_high, size=(n, 2))


class RoomsSim:
    """A batch of rooms worlds stepped together (implements :class:`~dirl_cli.envs.base.VecSim`).

    State and observation are both the position ``(s0, s1)``. The batch size is set by
    :meth:`reset`.

    Args:
        world: The layout, as a :class:`RoomsWorld` or the definition to build one from.
    """

    obs_dim = 2
    obs_names = ("s0", "s1")
    act_dim = 2
    array_rows = True  # positions in arrays: any batch size (envs.base.ArrayRows)
    state_dim = 2
    can_restore = True
    states_observed = True  # the position is both
    policy_head = "heading"  # ARS policies output a displacement (algos/nets.py, HEADS)

    def __init__(self, world: RoomsWorld | RoomsEnvDef):
        self.world = world if isinstance(world, RoomsWorld) else RoomsWorld(world)
        self.act_low = -np.ones(2)
        self.act_high = np.ones(2)
        # the states one row per axis (2, n) and their interval indices times L, as
        # RoomsWorld._move takes and gives them
        self._states: np.ndarray | None = None
        self._j: np.ndarray | None = None

    def initial_states(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return self.world.sample_initial(n, rng)

    def states_valid(self, states: np.ndarray) -> np.ndarray:
        """Bool (n,): the states (n, 2) are free points of this world (checks saved runs)."""
        return self.world.is_free(states)

    def reset(self, states: np.ndarray) -> np.ndarray:
        """Put the batch into ``states`` (n, 2); raises ``ValueError`` for blocked points."""
        s = np.array(states, dtype=np.float64)
        if s.ndim != 2 or s.shape[1] != 2:
            raise ValueError(f"states must have shape (n, 2), got {s.shape}")
        j = self.world._index(s)
        bad = ~self.world._free(j)
        if bad.any():
            p = s[np.flatnonzero(bad)[0]]
            raise ValueError(f"state ({p[0]:g}, {p[1]:g}) is inside a wall or outside the grid")
        self._states = np.ascontiguousarray(s.T)
        self._j = np.ascontiguousarray(np.multiply(j, self.world._L).T)
        return s.copy()

    def step(self, actions: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        if self._states is None:
            raise RuntimeError("RoomsSim.step called before reset")
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != self._states.shape[::-1]:
            raise ValueError(f"actions must have shape {self._states.shape[::-1]}, got {a.shape}")
        if active is not None:
            active = np.asarray(active, dtype=bool)
        self._states, self._j = self.world._move(self._states, a, self._j, active)
        return self._states.T.copy()

    def get_states(self) -> np.ndarray:
        if self._states is None:
            raise RuntimeError("RoomsSim.get_states called before reset")
        return self._states.T.copy()

    def close(self) -> None:
        self._states = self._j = None
