"""The rooms hot paths give the same bits as the plain formulas they replace: the grid
search, the route reward, the box predicates, the heading head, the edge env's shortcuts
for constant safety, and the chunked start states of the region checks."""

from __future__ import annotations

from collections import deque
from pathlib import Path

import numpy as np
import pytest

from dirl_cli.algos.nets import heading
from dirl_cli.envs.edge import EdgeTask, EdgeVecEnv
from dirl_cli.envs.rooms import route
from dirl_cli.envs.rooms.predicates import CentreBoxValue
from dirl_cli.envs.rooms.sim import RoomsSim, RoomsWorld
from dirl_cli.predicates.bind import ConstValue
from dirl_cli.predicates.program import compile_numpy
from dirl_cli.task.config import load_task

ROOT = Path(__file__).resolve().parents[2]


def _world(name: str = "rooms16-blocked") -> RoomsWorld:
    return RoomsWorld(load_task(ROOT / "dirl_cli/data/specs" / name / "phi5.yaml").env)


def _box(world, room, sign=1.0):
    lo, hi = world.centre_box(room)
    return CentreBoxValue(lo, hi, sign)


def _same(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def _bfs_by_hand(ok, goal):
    steps = np.full(ok.shape, -1, dtype=np.int64)
    steps[goal] = 0
    todo = deque(zip(*np.nonzero(goal), strict=True))
    while todo:
        i, j = todo.popleft()
        for a, b in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
            if 0 <= a < ok.shape[0] and 0 <= b < ok.shape[1] and ok[a, b] and steps[a, b] < 0:
                steps[a, b] = steps[i, j] + 1
                todo.append((a, b))
    return steps


def test_grid_search_by_waves_equals_breadth_first_search():
    rng = np.random.default_rng(3)
    for _ in range(200):
        shape = tuple(int(x) for x in rng.integers(1, 25, size=2))
        ok = rng.random(shape) < rng.uniform(0.3, 1.0)
        goal = ok & (rng.random(shape) < 0.05)
        if not goal.any():
            continue
        steps = route._bfs_steps(ok, goal)
        assert _same(steps, _bfs_by_hand(ok, goal))
        assert not steps.flags.writeable  # kept for the next caller: nobody may change it
        assert route._bfs_steps(ok.copy(), goal.copy()) is steps  # the same masks: kept


def _shaped_by_hand(shaped, obs, t):
    """The bilinear detour written corner by corner, as the route reward defines it."""
    s = obs[:, :2]
    u = (s - shaped.origin) / shaped.h
    cell = np.clip(np.floor(u).astype(np.int64), 0, shaped.top)
    f = np.clip(u - cell, 0.0, 1.0)
    i, j = cell[:, 0], cell[:, 1]
    w00 = (1 - f[:, 0]) * (1 - f[:, 1])
    w10 = f[:, 0] * (1 - f[:, 1])
    w01 = (1 - f[:, 0]) * f[:, 1]
    w11 = f[:, 0] * f[:, 1]
    e, v = shaped.detour, shaped.valid
    num = w00 * e[i, j] + w10 * e[i + 1, j] + w01 * e[i, j + 1] + w11 * e[i + 1, j + 1]
    den = w00 * v[i, j] + w10 * v[i + 1, j] + w01 * v[i, j + 1] + w11 * v[i + 1, j + 1]
    extra = np.divide(num, den, out=np.zeros_like(num), where=den > 0)
    return np.where(t > 0, t, t - extra)


@pytest.mark.parametrize("room,avoid", [((0, 1), (1, 1)), ((3, 3), None), ((0, 3), (0, 2))])
def test_route_reward_equals_the_corner_by_corner_formula(room, avoid):
    world = _world()
    target = _box(world, room)
    safe = None if avoid is None else _box(world, avoid, -1.0)
    shaped = route.route_shaped(world, target, safe)
    assert shaped is not None
    rng = np.random.default_rng(0)
    pts = rng.uniform(world.low, world.high, size=(4000, 2))
    pts = pts[world.is_free(pts)]
    grid = np.stack(np.meshgrid(*route._grid(world, 0.5), indexing="ij"), -1).reshape(-1, 2)
    pts = np.concatenate([pts, grid[world.is_free(grid)]])  # cell corners and edges too
    for batch in (pts, pts[:1], pts[:60]):
        t = target(batch)
        assert _same(shaped(batch), _shaped_by_hand(shaped, batch, t))
        assert _same(shaped.given_target(batch, t), _shaped_by_hand(shaped, batch, t))
    # a batch with no detour anywhere hands the target's own array back
    inside = pts[target(pts) > 0][:10]
    t = target(inside)
    assert shaped.given_target(inside, t) is t


def test_box_predicates_equal_their_compiled_programs():
    world = _world()
    rng = np.random.default_rng(1)
    obs = rng.uniform(world.low - 3, world.high + 3, size=(3000, 2))
    lo, hi = world.centre_box((1, 2))
    obs[:40] = np.array([lo, hi, (lo[0], hi[1]), (hi[0], lo[1])] * 10)  # on the boundary
    obs[40:50] = -0.0
    for sign in (1.0, -1.0):
        fn = CentreBoxValue(lo, hi, sign)
        compiled = compile_numpy(fn.expr)
        assert _same(fn(obs), compiled(obs))
        assert _same(fn(obs[3]), compiled(obs[3]))  # one observation


def _heading_by_hand(u):
    r = np.sqrt(u[..., 0] ** 2 + u[..., 1] ** 2)
    c = u * np.minimum(1.0, 1.0 / np.maximum(r, 1.0))[..., None]
    s = np.where(c[..., 0] < 0.0, -1.0, 1.0)
    theta = np.arctan2(s * c[..., 1], s * c[..., 0])
    return np.stack([s * np.minimum(r, 1.0), theta * (2.0 / np.pi)], axis=-1)


def test_heading_equals_its_formula():
    rng = np.random.default_rng(2)
    u = np.tanh(3 * rng.normal(size=(5000, 2)))
    u[:30] = 0.0
    u[30:60, 0] = -0.0
    u[60:90] = rng.uniform(-1, 1, size=(30, 2))
    assert _same(heading(u), _heading_by_hand(u))


class _Plain:
    """A QuantFn the edge env cannot see through (a plain callable)."""

    def __init__(self, fn):
        self.fn = fn

    def __call__(self, obs):
        return self.fn(obs)


def _rollouts(task: EdgeTask, seed: int = 0, shortcut: bool = False):
    env = EdgeVecEnv(task, 60)
    assert env._always_true == shortcut
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(3):
        env.reset(rng)
        while not env.done.all():
            act = rng.uniform(-1, 1, size=(60, 2))
            out.append(env.step(act))
        out.append((env.ok.copy(), env.psi.copy(), env.unsafe.copy(), env.progress.copy()))
    return out, env.steps_taken


@pytest.mark.parametrize(
    "first,second",
    [(True, None), (True, True), ("avoid", True), (True, "avoid"), ("avoid", None)],
)
def test_constant_safety_shortcuts_give_the_plain_results(first, second):
    world = _world()
    target = _box(world, (1, 1))
    avoid = _box(world, (0, 1), -1.0)
    reward = route.route_shaped(world, target, None)

    def part(x, plain):
        if x is None:
            return None
        if x == "avoid":
            return _Plain(avoid) if plain else avoid
        const = ConstValue(np.inf)
        return _Plain(const) if plain else const

    starts = world.sample_initial(200, np.random.default_rng(5))
    runs = []
    for plain in (False, True):
        task = EdgeTask(
            sim=RoomsSim(world),
            start_states=starts,
            target=_Plain(target) if plain else target,
            safe_first=part(first, plain),
            safe_second=part(second, plain),
            horizon=30,
            needs_step=True,
            reach_reward=_Plain(reward) if plain else reward,
        )
        runs.append(
            _rollouts(task, shortcut=not plain and first is True and second in (True, None))
        )
    (fast, fast_steps), (slow, slow_steps) = runs
    assert fast_steps == slow_steps
    assert len(fast) == len(slow)
    for a, b in zip(fast, slow, strict=True):
        for x, y in zip(a, b, strict=True):
            assert _same(x, y)


def test_region_starts_chunked_are_the_first_kept_draws(monkeypatch):
    from dirl_cli.task import starts
    from dirl_cli.task.bind import bind_task

    bound = bind_task(load_task(ROOT / "dirl_cli/data/specs/rooms16-blocked/phi5.yaml"))
    from dirl_cli.envs.abilities import RegionSampling, get

    sampling = get(bound, RegionSampling)
    edges = [e for e in bound.graph.edges if e.src != bound.graph.initial]
    for edge in edges[:4]:
        chunked = starts._edge_starts(bound, edge, sampling, np.random.default_rng(7))
        monkeypatch.setattr(starts, "START_CHUNK", starts.REGION_DRAWS)  # all at once
        whole = starts._edge_starts(bound, edge, sampling, np.random.default_rng(7))
        monkeypatch.undo()
        assert _same(chunked, whole)


def test_judge_once_per_distinct_trace_gives_each_rollouts_verdict():
    from dirl_cli.spec.ast import atoms
    from dirl_cli.spec.semantics import satisfied_by_prefix
    from dirl_cli.task.bind import bind_task
    from dirl_cli.task.rollouts import judge

    bound = bind_task(load_task(ROOT / "dirl_cli/data/specs/rooms9/phi5.yaml"))
    world = _world("rooms9")
    rng = np.random.default_rng(4)
    centres = np.array([np.mean(world.centre_box(r), axis=0) for r in world.rooms()])
    # walks that hop between room centres (so atoms hold), some of them repeated
    walks = centres[rng.integers(0, len(centres), size=(40, 12))]
    traj = np.concatenate([walks, walks[:15], walks[:5]])
    lengths = rng.integers(0, 12, size=len(traj))
    lengths[40:55] = lengths[:15]
    got = judge(bound, traj, lengths)
    spec = bound.task.spec
    want = []
    for x, n in zip(traj, lengths, strict=True):
        vals = {a: bound.fns[a](x[: n + 1]) > 0 for a in atoms(spec)}
        want.append(satisfied_by_prefix(spec, vals, length=int(n) + 1))
    assert got.tolist() == want
    assert 0 < sum(want) < len(want)  # both verdicts occur


def _through_by_hand(w, s, t, js, jt):
    """The door test as first written: True where the segment may be taken."""
    ws, wt = w._wall_j[js], w._wall_j[jt]
    cross = ws != wt
    room_above = (t > s) == ws
    line = w._edges_j.take(2 * np.where(ws, js, jt) + room_above)
    d = t - s
    ratio = np.divide(d[:, ::-1], d, out=np.zeros_like(d), where=cross)
    x = s[:, ::-1] + (line - s) * ratio
    jo = js[:, ::-1]
    through = ((x >= w._span_lo_j[jo]) & (x <= w._span_hi_j[jo])) | ~cross
    return through[:, 0] & through[:, 1]


def test_moves_through_doors_equal_the_first_door_test():
    w = _world()
    rng = np.random.default_rng(6)
    p, (d0, d1) = w.period, w.door
    for k in range(60):
        n = 400
        s = rng.uniform(w.low, w.high, size=(n, 2))
        if k % 2:  # on and next to the door spans' and rooms' edges
            edge = rng.choice([d0, d1, w.room_size, 0.0], size=(n, 2))
            s = rng.integers(0, 4, size=(n, 2)) * p + edge + rng.choice([0, 1e-9, -1e-9], (n, 2))
        s = s[w.is_free(s)]
        a = rng.uniform(-1.2, 1.2, size=(len(s), 2))
        js = w._index(s)
        # one row per axis, the indices times L, as RoomsSim keeps them
        moved, jm = w._move(s.T.copy(), a, (js * w._L).T.copy())
        moved, jm = moved.T, jm.T
        v, theta = np.clip(a, -1, 1)[:, 0], np.clip(a, -1, 1)[:, 1] * (np.pi / 2)
        t = s + np.stack([v * np.cos(theta), v * np.sin(theta)], axis=1)
        jt = w._index(t)
        ok = w._free(jt) & _through_by_hand(w, s, t, js, jt)
        assert _same(moved, np.where(ok[:, None], t, s))
        assert _same(jm, np.where(ok[:, None], jt, js) * w._L)
        assert _same(w._move(s.T.copy(), a)[0].T, moved)  # the start's indices computed
        assert _same(w.step_batch(s, a), moved)
        assert 0 < ok.sum() < len(ok)


def test_kept_grid_searches_stay_within_their_budget(monkeypatch):
    monkeypatch.setattr(route, "_BFS_CACHE", {})
    monkeypatch.setattr(route, "_BFS_CACHE_BYTES", 3 * 8 * 100)  # three 10 x 10 searches
    rng = np.random.default_rng(8)
    for _ in range(10):
        ok = rng.random((10, 10)) < 0.8
        goal = np.zeros((10, 10), dtype=bool)
        goal[0, 0] = ok[0, 0] = True
        steps = route._bfs_steps(ok, goal)
        assert _same(steps, _bfs_by_hand(ok, goal))
        assert sum(v.nbytes for v in route._BFS_CACHE.values()) <= 3 * 8 * 100
    assert len(route._BFS_CACHE) == 3


def test_the_route_reward_takes_a_non_finite_state_without_raising():
    """A NaN or infinite coordinate goes to the grid's edge cells (as the clipped integer
    cast did before the speed-up): the value is computed, not an IndexError."""
    from dirl_cli.envs.abilities import RouteShaping, get
    from dirl_cli.task.bind import bind_task

    bound = bind_task(load_task(ROOT / "dirl_cli/data/specs/rooms16-blocked/phi1.yaml"))
    target = bound.pred_fn(bound.graph.target(bound.graph.edges[0]))
    shaped = get(bound, RouteShaping).route_reward(target, None)
    obs = np.array([[np.nan, 3.0], [1.0, 1.0], [np.inf, -np.inf]])
    value = shaped(obs)
    assert value.shape == (3,) and np.isfinite(value[1])
