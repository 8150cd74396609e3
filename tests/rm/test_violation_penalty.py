"""The reward-machine methods' violation penalty: on every shipped spec, no episode that ends
in the sink scores above one that ends in the terminal state (discounted, within the
methods' episode horizon), for any loop rewards in the world's bound."""

from dataclasses import replace
from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dirl_cli.envs.registry import predicate_registry
from dirl_cli.methods.product import (
    RMConfig,
    auto_violation_penalty,
    episode_horizon,
    loop_reward_bound,
    violation_penalty,
)
from dirl_cli.predicates.bind import bind_atoms
from dirl_cli.rm import LOSS, PROGRESS, compile_machine
from dirl_cli.rm.step import MachineStepper
from dirl_cli.task.config import load_task

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted(ROOT.glob("specs/**/*.yaml")) + sorted(ROOT.glob("dirl_cli/data/specs/**/*.yaml"))
GAMMA = RMConfig().gamma


def penalised(path):
    """(machine with the default penalty, horizon, loop bound B) of a shipped task."""
    task = load_task(path)
    cfg = RMConfig()
    m = compile_machine(task.spec)
    m = replace(m, sink_reward=violation_penalty(m, cfg, task.env))
    return m, episode_horizon(m, cfg), loop_reward_bound(cfg, task.env)


def walk_return(m, steps, horizon, bound, rng):
    """One episode of at most ``horizon`` rewards through the machine: each step takes a
    random enabled transition (a letter that fires it), loops and live losses paying a
    random reward in [-bound, bound] (half the time an extreme). Returns (end, return)."""
    u, ret = m.initial, 0.0
    for t in range(min(steps, horizon)):
        out = m.outgoing(u)
        tr = out[int(rng.integers(len(out)))]
        if tr.kind == PROGRESS:
            r = m.progress_reward
        elif tr.kind == LOSS and tr.dst == m.sink:
            r = m.sink_reward
        else:
            r = (
                float(rng.choice([-bound, bound]))
                if rng.random() < 0.5
                else rng.uniform(-bound, bound)
            )
        ret += GAMMA**t * r
        u = tr.dst
        if u in (m.terminal, m.sink):
            return u, ret
    return u, ret


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: str(p.relative_to(ROOT)))
def test_the_extremes_are_ordered_on_every_shipped_spec(path):
    """The worst satisfying episode (every step before the last pays -B) beats the best
    violating one (every other step pays +B, every progress edge taken, the sink at the
    last step) -- the bound the default penalty is built on."""
    m, h, b = penalised(path)
    if m.sink is None:
        return
    worst_accept = sum(-b * GAMMA**t for t in range(h - 1)) + GAMMA ** (h - 1) * m.progress_reward
    n_prog = sum(1 for t in m.transitions if t.kind == PROGRESS)
    best_sunk = sum(b * GAMMA**t for t in range(h - 1)) + n_prog * m.progress_reward
    best_sunk += GAMMA ** (h - 1) * m.sink_reward
    assert m.sink_reward < 0 and worst_accept > best_sunk


@settings(max_examples=40, deadline=None)
@given(st.sampled_from(SHIPPED), st.integers(0, 2**32 - 1))
def test_no_violating_walk_scores_above_a_satisfying_one(path, seed):
    m, h, b = penalised(path)
    rng = np.random.default_rng(seed)
    accepted, sunk = [], []
    for _ in range(300):
        end, ret = walk_return(m, int(rng.integers(1, h + 1)), h, b, rng)
        if end == m.terminal:
            accepted.append(ret)
        elif end == m.sink:
            sunk.append(ret)
    if accepted and sunk:
        assert min(accepted) > max(sunk)


def test_the_penalty_can_be_set_and_turned_off():
    m = compile_machine(load_task(ROOT / "specs/rooms9/phi4.yaml").spec)
    env = load_task(ROOT / "specs/rooms9/phi4.yaml").env
    assert violation_penalty(m, RMConfig(violation_penalty=0.0), env) == 0.0
    assert violation_penalty(m, RMConfig(violation_penalty=-5.0), env) == -5.0
    # rooms9: a 3 x 3 grid of period 10, so B = 60
    assert loop_reward_bound(RMConfig(), env) == 60.0
    assert auto_violation_penalty(m, 50, 1.0, 1.0) == -(2 * 50 + 1 + 1)


def discounted(stepper, path):
    u = stepper.reset(path[:1])
    ret = 0.0
    for t, p in enumerate(path[1:]):
        u, r = stepper.step(u, p[None, :])
        ret += GAMMA**t * float(r[0])
        if stepper.done(u)[0]:
            return int(u[0]), ret
    return int(u[0]), ret


def line(*corners, step=2.2):
    pts = [np.array(corners[0], dtype=float)]
    for a, b in pairwise(corners):
        a, b = np.array(a, dtype=float), np.array(b, dtype=float)
        n = int(np.ceil(np.abs(b - a).sum() / step))
        pts += [a + (b - a) * (i + 1) / n for i in range(n)]
    return np.array(pts)


def test_rooms9_phi4_through_the_obstacle_no_longer_pays():
    """Straight from the start through the obstacle room (1, 0) into (2, 0) against the
    detour through (1, 1): without the penalty the violation scores higher (the flaw), with
    the default penalty it scores far lower."""
    task = load_task(ROOT / "specs/rooms9/phi4.yaml")
    fns = bind_atoms(task.spec, predicate_registry(task.env), task.env)
    base = compile_machine(task.spec)
    straight = line((4, 4), (24, 4))
    detour = line((4, 4), (4, 14), (24, 14), (24, 4))
    got = {}
    for name, cfg in (("off", RMConfig(violation_penalty=0.0)), ("on", RMConfig())):
        m = replace(base, sink_reward=violation_penalty(base, cfg, task.env))
        stepper = MachineStepper(m, fns)
        (us, rs), (ud, rd) = discounted(stepper, straight), discounted(stepper, detour)
        assert us == m.sink and ud == m.terminal
        got[name] = (rs, rd)
    assert got["off"][0] > got["off"][1]  # the flaw the penalty removes
    assert got["on"][0] < got["on"][1]


def test_a_live_loss_pays_the_new_states_loop_reward():
    """9-rooms phi5: entering the obstacle loses the (2, 0) branch; the step pays the loop
    reward of the state that waits for (0, 2), not 0."""
    task = load_task(ROOT / "specs/rooms9/phi5.yaml")
    fns = bind_atoms(task.spec, predicate_registry(task.env), task.env)
    m = compile_machine(task.spec)
    stepper = MachineStepper(m, fns)
    centre = np.array([[14.0, 4.0]])  # room (1, 0)
    nxt, rew = stepper.step(np.array([m.initial]), centre)
    t = m.next_state(m.initial, m.letter(a for a in m.atoms if fns[a](centre)[0] > 0))
    assert t.kind == LOSS and t.dst != m.sink and int(nxt[0]) == t.dst
    # from (14, 4): the (0, 2) box [3, 5] x [23, 25] is 9 + 19 = 28 away in L1
    assert rew[0] == pytest.approx(-28.0)
