"""CartPole's `ensuring upright` (issue 27): the shaped reward must say how long a rollout
stayed safe. With each step after a fall charged the least reward a step can earn
(``train.violation_worst``, on by default where actions are Discrete) ARS learns the shipped task's
first edge in a few iterations; with the violating step's own reward (the rooms worlds'
charge) falling costs no more than standing still, and its policy after 100 iterations never succeeds."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("gymnasium")

from dirl_cli.algos.ars import ARSConfig, evaluate_success, learn
from dirl_cli.methods.edges import (
    can_violate,
    charges_worst,
    edge_key,
    edge_task,
    violation_floor,
)
from dirl_cli.task.bind import bind_task
from dirl_cli.task.catalog import shipped_tasks
from dirl_cli.task.config import load_task


@pytest.fixture(scope="module")
def bound():
    b = bind_task(load_task(shipped_tasks()["cartpole/shuttle"]))
    yield b
    b.close()


def test_the_floor_is_the_least_reward_over_the_observation_bounds(bound):
    assert bound.task.train.violation_worst is None and charges_worst(bound)  # Discrete: on
    first = bound.graph.outgoing(bound.graph.initial)[0]
    assert can_violate(first)
    # right_of(0.5) over x in [-4.8, 4.8]: -5.3; upright(0.15) over |theta| <= 0.418: -0.268
    assert violation_floor(bound, first) == pytest.approx(-5.3 - (0.4189 - 0.15), abs=1e-3)


def test_the_setting_is_in_the_key_only_where_the_edge_has_a_safe_set(bound, tmp_path):
    first = bound.graph.outgoing(bound.graph.initial)[0]
    on = edge_key(bound, first, [], "w")
    off_task = replace(bound.task, train=replace(bound.task.train, violation_worst=False))
    off = edge_key(replace(bound, task=off_task), first, [], "w")
    assert on.key != off.key
    point = bind_task(load_task(shipped_tasks()["pointmass/two-goals"]))
    assert not charges_worst(point)  # continuous actions: the violating step's own reward
    point.close()
    (tmp_path / "t.yaml").write_text("env: cartpole\nspec: right_of(0.5)\n")
    plain = bind_task(load_task(tmp_path / "t.yaml"))
    edge = plain.graph.outgoing(plain.graph.initial)[0]
    assert not can_violate(edge)
    no = replace(plain.task, train=replace(plain.task.train, violation_worst=False))
    assert (
        edge_key(plain, edge, [], "w").key == edge_key(replace(plain, task=no), edge, [], "w").key
    )
    plain.close()


def _learn(bound, worst: bool, seed: int = 0):
    b = replace(
        bound, task=replace(bound.task, train=replace(bound.task.train, violation_worst=worst))
    )
    b._sim = bound.sim
    rng = np.random.default_rng(seed)
    first = b.graph.outgoing(b.graph.initial)[0]
    etask = edge_task(b, first, b.sim.initial_states(500, rng))
    res = learn(etask, ARSConfig(step_size=1.0), rng, episodes=6000)
    return res, evaluate_success(res.policy, etask, 200, np.random.default_rng(1))[0]


def test_ars_learns_the_first_edge_only_with_the_floor(bound):
    res, success = _learn(bound, worst=True)
    assert success >= 0.95, (success, res.log[-1])
    res, success = _learn(bound, worst=False)
    assert success == 0.0, res.log[-1]
