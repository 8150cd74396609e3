"""The route-shaped reach reward of rooms edges and the heading policy head."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dirl_cli.algos.nets import MLPPolicy, heading, init_mlp
from dirl_cli.config import load_task
from dirl_cli.envs.rooms.predicates import CentreBoxValue
from dirl_cli.envs.rooms.route import reachable, route_shaped
from dirl_cli.envs.rooms.sim import RoomsWorld

ROOT = Path(__file__).resolve().parents[2]


def _world(name: str) -> RoomsWorld:
    return RoomsWorld(load_task(ROOT / "specs" / name / "phi1.yaml").env)


def _reach(world, room, sign=1.0):
    lo, hi = world.centre_box(room)
    return CentreBoxValue(lo, hi, sign)


def _climb(world, value, s, steps=200):
    """Greedy ascent of ``value`` in steps of 0.5 (8 directions, free moves only)."""
    dirs = 0.5 * np.array([(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)])
    s = np.asarray(s, dtype=np.float64)
    for _ in range(steps):
        if value(s[None])[0] > 0:
            return s
        cand = s + dirs
        moved = world.step_batch(np.repeat(s[None], 8, 0), heading(dirs))
        ok = np.isclose(moved, cand).all(1)  # the move is free
        vals = np.where(ok, value(cand), -np.inf)
        if vals.max() <= value(s[None])[0]:
            return s  # stuck: a local maximum outside the target
        s = cand[int(np.argmax(vals))]
    return s


def test_turning_move_has_no_maximum_in_the_corner():
    world = _world("rooms16-open")
    target = _reach(world, (1, 0))
    shaped = route_shaped(world, target, None)
    assert shaped is not None
    corner = np.array([[7.9, 10.1]])  # room (0, 1)'s corner nearest the target box
    assert target(corner)[0] == pytest.approx(-10.2)  # L1: near the best in room (0, 1)
    assert shaped(corner)[0] < target(corner)[0] - 5  # the detour through a door counts
    assert target(_climb(world, target, corner[0])[None])[0] < 0  # L1 ascent stays there
    assert target(_climb(world, shaped, corner[0])[None])[0] > 0  # the shaped one gets there


def test_sideways_obstacle_edge_goes_round_the_box():
    world = _world("rooms16-blocked")
    target, avoid = _reach(world, (0, 2)), _reach(world, (0, 1), -1.0)
    shaped = route_shaped(world, target, avoid)
    s = _climb(world, shaped, np.array([4.0, 11.0]))
    assert target(s[None])[0] > 0
    # the climb never entered the obstacle box: its value stays safe along a straight check
    assert avoid(s[None])[0] > 0


def test_straight_edge_reward_is_the_target_value_bit_for_bit():
    world = _world("rooms9")
    target = _reach(world, (2, 0))
    shaped = route_shaped(world, target, None)
    rng = np.random.default_rng(0)
    pts = np.concatenate([rng.uniform([0, 0], [8, 8], (500, 2)), rng.uniform([10, 0], [18, 8], (500, 2)),
                          rng.uniform([8, 3], [10, 5], (100, 2))])  # fmt: skip
    vals = target(pts)
    assert shaped is None or np.array_equal(shaped(pts), vals)


def test_inside_the_target_the_value_is_the_target_value():
    world = _world("rooms16-open")
    target = _reach(world, (1, 0))
    shaped = route_shaped(world, target, None)
    pts = np.random.default_rng(1).uniform([13.01, 3.01], [14.99, 4.99], (200, 2))
    assert np.array_equal(shaped(pts), target(pts)) and (shaped(pts) > 0).all()


def test_reachable_follows_doors_safety_and_length():
    world = _world("rooms16-blocked")
    start = np.random.default_rng(0).uniform([3, 3], [5, 5], (20, 2))
    assert reachable(world, _reach(world, (2, 0)), None, start).all()
    # (1, 1) from (0, 0) round by (1, 0): 2 doors, but not through (1, 0)'s box... still free
    assert reachable(world, _reach(world, (1, 1)), _reach(world, (1, 0), -1.0), start).all()
    # (0, 2) only through (0, 1): avoiding the whole room (0, 1) box keeps the way open
    assert reachable(world, _reach(world, (0, 2)), _reach(world, (0, 1), -1.0), start).all()
    # (2, 2) from (0, 2): the doors above are closed, the way round is far too long for 21 steps
    far = np.random.default_rng(0).uniform([3, 23], [5, 25], (20, 2))
    assert reachable(world, _reach(world, (2, 2)), None, far).all()
    assert not reachable(world, _reach(world, (2, 2)), None, far, max_length=21 * 2**0.5).any()


def test_heading_moves_by_the_displacement():
    rng = np.random.default_rng(0)
    u = rng.uniform(-1, 1, (1000, 2))
    u[:10, 0] = 0.0
    u[10:20, 1] = 0.0
    a = heading(u)
    theta = a[:, 1] * np.pi / 2
    moved = np.stack([a[:, 0] * np.cos(theta), a[:, 0] * np.sin(theta)], 1)
    want = u / np.maximum(1.0, np.linalg.norm(u, axis=1))[:, None]
    assert np.allclose(moved, want, atol=1e-12)
    assert (np.abs(a) <= 1.0 + 1e-12).all()
    # continuous in the displacement where the sign of v flips (u0 crossing 0)
    left, right = heading(np.array([[-1e-9, 0.5]])), heading(np.array([[1e-9, 0.5]]))
    tl, tr = left[0, 1] * np.pi / 2, right[0, 1] * np.pi / 2
    assert np.allclose([left[0, 0] * np.cos(tl), left[0, 0] * np.sin(tl)],
                       [right[0, 0] * np.cos(tr), right[0, 0] * np.sin(tr)], atol=1e-8)  # fmt: skip


def test_heading_head_is_saved_and_loaded():
    pol = init_mlp(2, 2, (8,), -np.ones(2), np.ones(2), np.random.default_rng(0))
    pol.head = "heading"
    tensors, arch = pol.to_state()
    assert arch["head"] == "heading"
    back = MLPPolicy.from_state(tensors, arch)
    obs = np.random.default_rng(1).uniform(0, 8, (50, 2))
    assert back.head == "heading" and np.array_equal(back.act(obs), pol.act(obs))
    box = init_mlp(2, 2, (8,), -np.ones(2), np.ones(2), np.random.default_rng(0))
    assert "head" not in box.to_state()[1]  # older runs' architecture, unchanged
    with pytest.raises(ValueError, match="head"):
        MLPPolicy.from_state(tensors, {**arch, "head": "polar"})


def test_heading_head_in_torch_equals_numpy():
    torch = pytest.importorskip("torch")
    from dirl_cli.algos.nets import to_torch_module

    pol = init_mlp(2, 2, (8,), -np.ones(2), np.ones(2), np.random.default_rng(0))
    pol.weights[-1] *= 20  # saturate some outputs
    pol.head = "heading"
    obs = np.random.default_rng(1).uniform(-20, 20, (200, 2))
    m = to_torch_module(pol).double()
    with torch.no_grad():
        got = m(torch.as_tensor(obs)).numpy()
    assert np.allclose(got, pol.act(obs), atol=1e-5)
