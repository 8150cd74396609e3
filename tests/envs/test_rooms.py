"""The rooms world: geometry, exact collisions, the batched simulator, the gymnasium env."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from dirl_cli.envs.base import VecSim
from dirl_cli.envs.rooms.envdef import RoomsEnvDef
from dirl_cli.envs.rooms.sim import RoomsSim, RoomsWorld, centre_box, envdef_errors

ROOT = Path(__file__).resolve().parents[2]

NINE = RoomsEnvDef(
    grid=(3, 3),
    blocked_doors=(((0, 1), (1, 1)), ((0, 2), (1, 2)), ((1, 1), (2, 1))),
    obstacles=((1, 0),),
    name="rooms9",
)
# A non-default geometry: period 7.5, doors [2, 4] (checks nothing assumes 8 / 2 / [3, 5]).
ODD = RoomsEnvDef(
    grid=(2, 3), blocked_doors=(((0, 1), (0, 2)),), room_size=6.0, wall=1.5, door=(2.0, 4.0)
)


def envdef_from_yaml(path: Path) -> RoomsEnvDef:
    d = yaml.safe_load(path.read_text())
    pair = tuple[int, int]
    return RoomsEnvDef(
        grid=pair(d["grid"]),
        blocked_doors=tuple((pair(a), pair(b)) for a, b in d.get("blocked_doors") or ()),
        start_room=pair(d.get("start_room", (0, 0))),
        room_size=float(d.get("room_size", 8.0)),
        wall=float(d.get("wall", 2.0)),
        door=tuple(float(x) for x in d.get("door", (3.0, 5.0))),
        obstacles=tuple(pair(o) for o in d.get("obstacles") or ()),
        name=d.get("name", path.stem),
    )


def action_for(d: tuple[float, float]) -> np.ndarray:
    """The action whose move is the displacement ``d`` (|d| <= 1)."""
    d0, d1 = d
    v = math.hypot(d0, d1)
    if d0 < 0:  # headings only span [-pi/2, pi/2]: go backwards
        v, d0, d1 = -v, -d0, -d1
    return np.array([v, math.atan2(d1, d0) / (math.pi / 2)])


def step1(world: RoomsWorld, s, d) -> np.ndarray:
    return world.step_batch(np.array([s], dtype=float), action_for(d)[None])[0]


# ---- an independent reference: the segment must be covered by the closed free boxes


def free_boxes(envdef: RoomsEnvDef) -> list[tuple[np.ndarray, np.ndarray]]:
    w = RoomsWorld(envdef)
    boxes = [w.room_box(r) for r in w.rooms()]
    boxes += [w.door_box(a, b) for a, b, is_open in w.doors() if is_open]
    return boxes


def ref_segment_free(boxes, s: np.ndarray, t: np.ndarray) -> bool:
    d = t - s
    spans = []
    for lo, hi in boxes:  # Liang-Barsky: the parameter interval of s + u d inside the box
        u0, u1 = 0.0, 1.0
        for k in range(2):
            if d[k] == 0.0:
                if not lo[k] <= s[k] <= hi[k]:
                    u0, u1 = 1.0, 0.0
            else:
                a, b = sorted(((lo[k] - s[k]) / d[k], (hi[k] - s[k]) / d[k]))
                u0, u1 = max(u0, a), min(u1, b)
        if u0 <= u1:
            spans.append((u0, u1))
    reach = 0.0
    for a, b in sorted(spans):
        if a > reach:
            return False
        reach = max(reach, b)
    return bool(spans) and min(a for a, _ in spans) == 0.0 and reach >= 1.0


def borderline(envdef: RoomsEnvDef, s: np.ndarray, t: np.ndarray, eps: float = 1e-9) -> bool:
    """The case touches a box edge or corner within rounding (either answer is right)."""
    p = envdef.period
    cuts = np.array([0.0, envdef.door[0], envdef.door[1], envdef.room_size])

    def near_cut(x: float) -> bool:
        f = np.remainder(x, p)
        return bool(np.min(np.abs(f - cuts)) < eps or p - f < eps)

    if any(near_cut(x) for x in (*s, *t)):
        return True
    d = t - s
    for k in range(2):
        if d[k] == 0.0:
            continue
        lo, hi = sorted((s[k], t[k]))
        for m in range(int(lo // p) - 1, int(hi // p) + 2):
            for line in (m * p, m * p + envdef.room_size):
                if lo <= line <= hi:
                    x = s[1 - k] + (line - s[k]) * d[1 - k] / d[k]
                    if near_cut(x):
                        return True
    return False


# ---- geometry


def test_default_geometry_boxes():
    w = RoomsWorld(NINE)
    lo, hi = w.room_box((2, 1))
    np.testing.assert_array_equal(lo, [20, 10])
    np.testing.assert_array_equal(hi, [28, 18])
    for r, c in w.rooms():
        lo, hi = w.centre_box((r, c))
        np.testing.assert_array_equal(lo, [10 * r + 3, 10 * c + 3])
        np.testing.assert_array_equal(hi, [10 * r + 5, 10 * c + 5])
    np.testing.assert_array_equal(w.low, [0, 0])
    np.testing.assert_array_equal(w.high, [28, 28])
    lo, hi = w.door_box((1, 0), (0, 0))  # vertical neighbours, either order
    np.testing.assert_array_equal(lo, [8, 3])
    np.testing.assert_array_equal(hi, [10, 5])
    lo, hi = w.door_box((2, 1), (2, 2))
    np.testing.assert_array_equal(lo, [23, 18])
    np.testing.assert_array_equal(hi, [25, 20])


def test_general_geometry_centre_box():
    lo, hi = centre_box(ODD, (1, 2))  # corner (7.5, 15) + (6/2 -/+ 1)
    np.testing.assert_allclose(lo, [9.5, 17.0])
    np.testing.assert_allclose(hi, [11.5, 19.0])


def test_doors_open_and_closed():
    w = RoomsWorld(NINE)
    assert not w.door_open((0, 1), (1, 1))
    assert not w.door_open((1, 1), (0, 1))
    assert not w.door_open((2, 1), (1, 1))
    assert w.door_open((0, 0), (1, 0))
    assert w.door_open((2, 2), (2, 1))
    assert sum(1 for *_, is_open in w.doors()) == 12
    assert sum(1 for *_, is_open in w.doors() if not is_open) == 3
    with pytest.raises(ValueError, match="not adjacent"):
        w.door_open((0, 0), (1, 1))
    with pytest.raises(ValueError, match="grid"):
        w.door_open((2, 0), (3, 0))


def test_is_free_and_room_of():
    w = RoomsWorld(NINE)
    pts = np.array(
        [
            [4, 4],  # room (0, 0)
            [8, 4],  # room (0, 0)'s top edge, on the door span
            [8, 1],  # the same edge off the door: still the room (closed)
            [8.5, 4],  # the open door (0, 0)-(1, 0)
            [8.5, 2.9],  # wall beside it
            [8.5, 14],  # the closed door (0, 1)-(1, 1)
            [9, 9],  # a wall crossing
            [10, 4],  # room (1, 0)'s bottom edge
            [4, 9],  # the open door (0, 0)-(0, 1)
            [28, 28],  # the grid's top-right corner
            [28.5, 4],  # above the grid
            [-0.1, 4],  # below it
            [4, 28.01],  # right of it
            [np.nan, 4],
        ]
    )
    expect = [1, 1, 1, 1, 0, 0, 0, 1, 1, 1, 0, 0, 0, 0]
    np.testing.assert_array_equal(w.is_free(pts), np.array(expect, dtype=bool))
    rooms = w.room_of(pts)
    np.testing.assert_array_equal(rooms[0], [0, 0])
    np.testing.assert_array_equal(rooms[3], [-1, -1])
    np.testing.assert_array_equal(rooms[7], [1, 0])
    np.testing.assert_array_equal(rooms[9], [2, 2])


@pytest.mark.parametrize(
    ("envdef", "message"),
    [
        (RoomsEnvDef(grid=(3, 3), blocked_doors=(((0, 0), (1, 1)),)), "not adjacent"),
        (RoomsEnvDef(grid=(3, 3), blocked_doors=(((2, 0), (3, 0)),)), "outside the 3 x 3 grid"),
        (RoomsEnvDef(grid=(3, 3), start_room=(0, 3)), "room (0, 3) is outside the 3 x 3 grid"),
        (RoomsEnvDef(grid=(3, 3), obstacles=((5, 5),)), "room (5, 5) is outside"),
        (RoomsEnvDef(grid=(0, 3)), "at least one row"),
        (RoomsEnvDef(grid=(3, 3), wall=1.0), "thicker than a step"),
        (RoomsEnvDef(grid=(3, 3), room_size=1.5, door=(0.5, 1.0)), "room_size"),
        (RoomsEnvDef(grid=(3, 3), door=(5.0, 3.0)), "door must be"),
        (RoomsEnvDef(grid=(3, 3), door=(0.5, 2.0)), "too close to a room corner"),
    ],
)
def test_envdef_errors(envdef, message):
    errors = envdef_errors(envdef)
    assert any(message in e for e in errors), errors
    with pytest.raises(ValueError, match="invalid rooms definition"):
        RoomsWorld(envdef)


def test_envdef_errors_none_for_good_layouts():
    assert envdef_errors(NINE) == []
    assert envdef_errors(ODD) == []


# ---- dynamics, hand-computed


@pytest.mark.parametrize(
    ("start", "move", "moves"),
    [
        # free moves inside a room, at full speed, backwards
        ((4.0, 4.0), (1.0, 0.0), True),
        ((4.0, 4.0), (0.0, -1.0), True),
        ((4.0, 4.0), (-0.6, 0.8), True),
        # into a wall
        ((7.5, 1.0), (1.0, 0.0), False),
        ((1.0, 7.5), (0.0, 1.0), False),
        # ending exactly on a room's edge is fine (rooms are closed)
        ((7.5, 1.0), (0.5, 0.0), True),
        # through the open door (0, 0)-(1, 0): into it, along it, out of it
        ((7.5, 4.0), (1.0, 0.0), True),
        ((8.5, 4.0), (1.0, 0.0), True),
        ((9.5, 4.0), (1.0, 0.0), True),
        ((10.5, 4.0), (-1.0, 0.0), True),
        # into the closed door (0, 1)-(1, 1), from either side
        ((7.5, 14.0), (1.0, 0.0), False),
        ((10.5, 14.0), (-1.0, 0.0), False),
        # through the open door (0, 0)-(0, 1) sideways
        ((4.0, 7.5), (0.0, 1.0), True),
        ((4.0, 9.5), (0.0, 1.0), True),
        # leaving the grid on each side
        ((0.5, 4.0), (-1.0, 0.0), False),
        ((27.5, 4.0), (1.0, 0.0), False),
        ((4.0, 0.5), (0.0, -1.0), False),
        ((4.0, 27.5), (0.0, 1.0), False),
        # sliding along a door's edge (the corridor is closed): in, along, not off it
        ((7.5, 3.0), (1.0, 0.0), True),
        ((8.5, 3.0), (1.0, 0.0), True),
        ((8.5, 5.0), (1.0, 0.0), True),
        ((8.5, 3.0), (0.0, -0.1), False),
        ((8.5, 5.0), (0.0, 0.1), False),
        # diagonal moves near a door's corners: the segment clips the wall corner ...
        ((7.8, 2.7), (0.6, 0.6), False),  # crosses s0 = 8 at s1 = 2.9
        ((9.6, 4.7), (0.6, 0.6), False),  # crosses s0 = 10 at s1 = 5.1
        ((2.7, 7.8), (0.6, 0.6), False),  # crosses s1 = 8 at s0 = 2.9
        ((10.2, 5.5), (-0.6, -0.6), False),  # crosses s0 = 10 at s1 = 5.3, going down
        # ... or just clears it (both ends are the same points' neighbours)
        ((7.6, 2.9), (0.6, 0.6), True),  # crosses s0 = 8 at s1 = 3.3
        ((9.8, 4.7), (0.6, 0.6), True),  # crosses s0 = 10 at s1 = 4.9
        ((2.9, 7.6), (0.6, 0.6), True),
        ((10.5, 5.1), (-0.6, -0.6), True),  # crosses s0 = 10 at s1 = 4.6
        # corner of a room to the wall crossing
        ((7.5, 7.5), (0.6, 0.6), False),
    ],
)
def test_hand_computed_moves(start, move, moves):
    w = RoomsWorld(NINE)
    got = step1(w, start, move)
    expect = np.add(start, move) if moves else np.array(start)
    np.testing.assert_allclose(got, expect, atol=1e-12)
    if not moves:
        np.testing.assert_array_equal(got, start)  # unchanged exactly


def test_walk_through_a_door_into_the_next_room():
    w = RoomsWorld(NINE)
    s = np.array([[6.5, 4.0]])
    for _ in range(5):
        s = w.step_batch(s, np.array([[1.0, 0.0]]))
    np.testing.assert_allclose(s, [[11.5, 4.0]])
    np.testing.assert_array_equal(w.room_of(s), [[1, 0]])


def test_actions_are_clipped_and_headings_scaled():
    w = RoomsWorld(NINE)
    s = np.array([[4.0, 4.0]] * 4)
    a = np.array([[5.0, 0.0], [-3.0, 0.0], [1.0, 7.0], [0.5, -0.5]])
    got = w.step_batch(s, a)
    np.testing.assert_allclose(got[0], [5.0, 4.0])  # v clipped to 1
    np.testing.assert_allclose(got[1], [3.0, 4.0])  # v clipped to -1
    np.testing.assert_allclose(got[2], [4.0, 5.0], atol=1e-12)  # theta = pi/2
    h = 0.5 / math.sqrt(2)
    np.testing.assert_allclose(got[3], [4.0 + h, 4.0 - h])  # theta = -pi/4


def test_nan_actions_and_states_stay_put_quietly():
    w = RoomsWorld(NINE)
    with np.errstate(all="raise"):
        got = w.step_batch(np.array([[4.0, 4.0], [np.nan, 1.0]]), np.array([[np.nan, 0.0], [1, 0]]))
    np.testing.assert_array_equal(got[0], [4.0, 4.0])
    assert np.isnan(got[1, 0])


def test_a_wall_state_never_moves():
    w = RoomsWorld(NINE)
    s = np.array([[9.0, 9.0], [8.5, 1.0]])
    np.testing.assert_array_equal(w.step_batch(s, np.array([[1.0, 0.3], [-1.0, 0.0]])), s)


# ---- dynamics, against the reference and per row

coord = st.floats(-1.5, 29.5, allow_nan=False)
act = st.floats(-1.5, 1.5, allow_nan=False)


def near_doors(rng: np.random.Generator, envdef: RoomsEnvDef, n: int) -> np.ndarray:
    """Points spread around every door's corridor (where the interesting cases are)."""
    w = RoomsWorld(envdef)
    boxes = [w.door_box(a, b) for a, b, _ in w.doors()]
    idx = rng.integers(0, len(boxes), n)
    lo = np.array([boxes[i][0] for i in idx]) - 1.5
    hi = np.array([boxes[i][1] for i in idx]) + 1.5
    return rng.uniform(lo, hi)


@pytest.mark.parametrize("envdef", [NINE, ODD], ids=["rooms9", "odd-geometry"])
def test_matches_reference_on_many_segments_near_doors(envdef):
    rng = np.random.default_rng(0)
    w = RoomsWorld(envdef)
    s = near_doors(rng, envdef, 20000)
    s = s[w.is_free(s)][:3000]
    a = rng.uniform(-1, 1, size=(len(s), 2))
    got = w.step_batch(s, a)
    moved = np.any(got != s, axis=1)
    boxes = free_boxes(envdef)
    v, th = a[:, 0], a[:, 1] * np.pi / 2
    t = s + np.stack([v * np.cos(th), v * np.sin(th)], axis=1)
    expect = np.array([ref_segment_free(boxes, s[i], t[i]) for i in range(len(s))])
    np.testing.assert_array_equal(moved, expect)
    assert 0.2 < expect.mean() < 0.95  # the sample has both outcomes in bulk


@settings(max_examples=300, deadline=None)
@given(s0=coord, s1=coord, a0=act, a1=act)
def test_matches_reference_hypothesis(s0, s1, a0, a1):
    w = RoomsWorld(NINE)
    s = np.array([s0, s1])
    a = np.clip([a0, a1], -1, 1)
    t = s + a[0] * np.array([np.cos(a[1] * np.pi / 2), np.sin(a[1] * np.pi / 2)])
    assume(not borderline(NINE, s, t))
    got = w.step_batch(s[None], a[None])[0]
    expect_free = bool(w.is_free(s)[0]) and ref_segment_free(free_boxes(NINE), s, t)
    np.testing.assert_array_equal(got, t if expect_free else s)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.tuples(coord, coord, act, act), min_size=1, max_size=40),
    st.sampled_from([NINE, ODD]),
)
def test_batch_equals_rows(rows, envdef):
    w = RoomsWorld(envdef)
    arr = np.array(rows, dtype=float)
    s, a = arr[:, :2], arr[:, 2:]
    batch = w.step_batch(s, a)
    single = np.concatenate([w.step_batch(s[i : i + 1], a[i : i + 1]) for i in range(len(s))])
    np.testing.assert_array_equal(batch, single)
    free_after = w.is_free(batch)
    np.testing.assert_array_equal(free_after | ~w.is_free(s), np.ones(len(s), dtype=bool))


def test_sample_initial_is_uniform_in_the_start_box():
    w = RoomsWorld(RoomsEnvDef(grid=(2, 2), start_room=(1, 1)))
    s = w.sample_initial(4000, np.random.default_rng(0))
    assert s.shape == (4000, 2)
    assert np.all((s >= [13, 13]) & (s <= [15, 15]))
    assert np.allclose(s.mean(axis=0), [14, 14], atol=0.05)
    again = w.sample_initial(4000, np.random.default_rng(0))
    np.testing.assert_array_equal(s, again)


# ---- the batched simulator


def test_sim_is_a_vecsim():
    sim = RoomsSim(NINE)
    assert isinstance(sim, VecSim)
    assert (sim.obs_dim, sim.act_dim, sim.state_dim) == (2, 2, 2)
    assert sim.can_restore
    np.testing.assert_array_equal(sim.act_low, [-1, -1])
    np.testing.assert_array_equal(sim.act_high, [1, 1])
    assert isinstance(RoomsSim(RoomsWorld(NINE)).world, RoomsWorld)


def test_sim_steps_only_active_rows():
    sim = RoomsSim(NINE)
    rng = np.random.default_rng(1)
    s0 = sim.reset(sim.initial_states(50, rng))
    active = rng.random(50) < 0.5
    a = rng.uniform(-1, 1, (50, 2))
    obs = sim.step(a, active)
    np.testing.assert_array_equal(obs[~active], s0[~active])
    np.testing.assert_array_equal(obs[active], sim.world.step_batch(s0, a)[active])
    np.testing.assert_array_equal(sim.get_states(), obs)
    obs2 = sim.step(a)  # default: all active
    np.testing.assert_array_equal(obs2, sim.world.step_batch(obs, a))


def test_sim_matches_world_over_a_rollout():
    sim = RoomsSim(NINE)
    rng = np.random.default_rng(2)
    p = near_doors(rng, NINE, 400)
    s = sim.reset(p[sim.world.is_free(p)])
    for _ in range(30):
        a = rng.uniform(-1, 1, s.shape)
        active = rng.random(len(s)) < 0.8
        expect = np.where(active[:, None], sim.world.step_batch(s, a), s)
        s = sim.step(a, active)
        np.testing.assert_array_equal(s, expect)


def test_sim_restores_states_and_returns_copies():
    sim = RoomsSim(NINE)
    s = sim.reset(np.array([[4.0, 4.0], [8.5, 4.0]]))
    s[0] = 99.0  # the caller's copy
    snap = sim.get_states()
    np.testing.assert_array_equal(snap, [[4.0, 4.0], [8.5, 4.0]])
    a = np.array([[1.0, 0.2], [1.0, 0.0]])
    first = sim.step(a)
    sim.reset(snap)
    np.testing.assert_array_equal(sim.step(a), first)


def test_sim_errors():
    sim = RoomsSim(NINE)
    with pytest.raises(RuntimeError, match="before reset"):
        sim.step(np.zeros((1, 2)))
    with pytest.raises(ValueError, match=r"state \(8.5, 1\) is inside a wall"):
        sim.reset(np.array([[4.0, 4.0], [8.5, 1.0]]))
    with pytest.raises(ValueError, match="shape"):
        sim.reset(np.zeros(2))
    sim.reset(np.array([[4.0, 4.0]]))
    with pytest.raises(ValueError, match="shape"):
        sim.step(np.zeros((2, 2)))
    sim.close()


# ---- env files


LAYOUTS = {
    "rooms9": ((3, 3), {((0, 1), (1, 1)), ((0, 2), (1, 2)), ((1, 1), (2, 1))}, {(1, 0)}),
    "rooms16-open": ((4, 4), set(), {(1, 0), (2, 3)}),
    "rooms16-blocked": (
        (4, 4),
        {((0, 1), (1, 1)), ((0, 2), (1, 2)), ((1, 3), (2, 3)), ((2, 2), (3, 2))},
        {(1, 0), (2, 3)},
    ),
}
KEYS = {"kind", "name", "description", "grid", "blocked_doors", "start_room"}
KEYS |= {"room_size", "wall", "door", "obstacles"}


@pytest.mark.parametrize("name", sorted(LAYOUTS))
def test_env_files(name):
    path = ROOT / "envs" / f"{name}.yaml"
    text = path.read_text()
    assert text.startswith("#")
    data = yaml.safe_load(text)
    assert data["kind"] == "rooms"
    assert set(data) <= KEYS
    assert isinstance(data["description"], str)
    envdef = envdef_from_yaml(path)
    grid, closed, obstacles = LAYOUTS[name]
    assert envdef.grid == grid
    assert {tuple(sorted(p)) for p in envdef.blocked_doors} == closed
    assert set(envdef.obstacles) == obstacles
    assert envdef.start_room == (0, 0)
    assert envdef_errors(envdef) == []
    w = RoomsWorld(envdef)
    assert {(a, b) for a, b, is_open in w.doors() if not is_open} == closed


# ---- the gymnasium env


def test_gym_env_passes_check_env():
    from gymnasium.utils.env_checker import check_env

    from dirl_cli.envs.rooms.gym_env import RoomsEnv

    env = RoomsEnv(NINE)
    check_env(env, skip_render_check=True)


def test_gym_env_api():
    from dirl_cli.envs.rooms.gym_env import RoomsEnv

    env = RoomsEnv(NINE)
    obs, info = env.reset(seed=3)
    assert info == {}
    assert obs.shape == (2,) and env.observation_space.contains(obs)
    assert np.all((obs >= 3) & (obs <= 5))
    np.testing.assert_array_equal(env.reset(seed=3)[0], obs)
    out = env.step(np.array([1.0, 0.0], dtype=np.float32))
    assert out[1:] == (0.0, False, False, {})
    np.testing.assert_allclose(out[0], obs + np.array([1.0, 0.0]))
    # Assumption 1: restore a state, replay the same action, get the same result
    saved = env.get_state()
    a = env.action_space.sample()
    first = env.step(a)[0]
    env.set_state(saved)
    np.testing.assert_array_equal(env.step(a)[0], first)
    obs, _ = env.reset(options={"state": [8.5, 4.0]})
    np.testing.assert_array_equal(obs, [8.5, 4.0])
    with pytest.raises(ValueError, match="inside a wall"):
        env.set_state([9.0, 9.0])
    with pytest.raises(ValueError, match="shape"):
        env.set_state([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="render"):
        RoomsEnv(NINE, render_mode="human")


def test_gym_env_needs_reset():
    import gymnasium as gym

    from dirl_cli.envs.rooms.gym_env import RoomsEnv

    env = RoomsEnv(NINE)
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros(2))
