"""Batched stepping and counterfactual experiences against the per-letter reference."""

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dirl_cli.envs.registry import predicate_registry
from dirl_cli.predicates.bind import bind_atoms
from dirl_cli.rm import LOOP, PROGRESS, compile_machine
from dirl_cli.rm.step import MachineStepper
from dirl_cli.spec import parse_spec
from dirl_cli.spec.ast import Atom
from dirl_cli.spec.semantics import quantitative
from dirl_cli.task.config import load_task
from tests.strategies import ATOM_NAMES, specs_st

ATOMS = [Atom(n) for n in ATOM_NAMES]
# fake quantitative functions: atom i is coordinate i of the observation
FNS = {a: (lambda obs, i=i: obs[:, i]) for i, a in enumerate(ATOMS)}


def reference_step(machine, u, ob):
    values = {a: np.array([ob[i]]) for i, a in enumerate(ATOMS)}
    t = machine.next_state(u, machine.letter(a for a in ATOMS if values[a][0] > 0))
    paying = u if t.kind == LOOP else t.dst  # a live loss pays its new state's loop reward
    if t.kind == PROGRESS:
        r = machine.progress_reward
    elif t.dst == machine.sink and u != machine.sink:
        r = machine.sink_reward
    elif machine.targets[paying] is not None:
        r = float(quantitative(machine.targets[paying], values)[0])
    else:
        r = 0.0
    return t.dst, r


@settings(max_examples=100, deadline=None)
@given(specs_st(), st.integers(0, 2**32 - 1), st.sampled_from([0, 16]))
def test_batched_step_matches_the_reference(spec, seed, table_atoms):
    """Both ways of stepping (letter table, cube matching) against the per-letter reference."""
    m = replace(compile_machine(spec, progress_reward=2.5), sink_reward=-7.0)
    stepper = MachineStepper(m, FNS, table_atoms=table_atoms)
    assert (stepper._table is not None) == (table_atoms >= len(m.atoms))
    rng = np.random.default_rng(seed)
    obs = rng.normal(size=(40, 3))
    states = rng.integers(0, m.n_states, size=40)
    nxt, rew = stepper.step(states, obs)
    for j in range(40):
        want_u, want_r = reference_step(m, int(states[j]), obs[j])
        assert nxt[j] == want_u
        assert rew[j] == pytest.approx(want_r)
    cf = stepper.counterfactual(obs)
    assert list(cf.states) == [u for u in range(m.n_states) if u not in (m.terminal, m.sink)]
    for j in range(0, 40, 7):
        for col, u in enumerate(cf.states):
            want_u, want_r = reference_step(m, int(u), obs[j])
            assert cf.next_states[j, col] == want_u
            assert cf.rewards[j, col] == pytest.approx(want_r)
            assert cf.done[j, col] == (want_u in (m.terminal, m.sink))


def test_reset_reads_the_first_observation():
    m = compile_machine(parse_spec("a; b"))
    stepper = MachineStepper(m, FNS)
    obs = np.array([[1.0, -1.0, 0.0], [-1.0, 1.0, 0.0]])
    assert list(stepper.reset(obs)) == [1, 0]
    # the second part reads from the next state on: b at the same step as a does not count
    assert list(stepper.reset(np.array([[1.0, 1.0, 0.0]]))) == [1]


def test_rooms9_phi5_with_the_real_predicates():
    task = load_task("specs/rooms9/phi5.yaml")
    fns = bind_atoms(task.spec, predicate_registry(task.env), task.env)
    m = compile_machine(task.spec)
    stepper = MachineStepper(m, fns)
    rooms = [(r, c) for r in range(3) for c in range(3)]
    centres = np.array([[10.0 * r + 4.0, 10.0 * c + 4.0] for r, c in rooms])  # box centres
    assert stepper.labels(centres).shape == (9, len(m.atoms))
    nxt, rew = stepper.step(np.zeros(9, dtype=np.int64), centres)
    got = {room: (int(u), float(r)) for room, u, r in zip(rooms, nxt, rew, strict=True)}
    # (2, 0) and (0, 2) are progress; the obstacle room (1, 0) loses the (2, 0) branch,
    # which moves to the state that waits for (0, 2) alone, paying that state's loop reward
    # (from (14, 4), the box [3, 5] x [23, 25] is 9 + 19 = 28 away in L1)
    assert got[(2, 0)] == (1, 1.0) and got[(0, 2)] == (1, 1.0)
    assert got[(1, 0)] == (2, -28.0)
    # elsewhere the loop pays the best target's value: from (4, 4) both boxes, [23, 25] x
    # [3, 5] and [3, 5] x [23, 25], are 19 away in L1, and avoid(1, 0) is +9 there
    assert got[(0, 0)] == (0, -19.0)


def test_crm_experiences_are_one_row_per_step_and_live_state():
    m = compile_machine(parse_spec("(a ensuring !c); b"))  # live: q0, q1; terminal, sink
    stepper = MachineStepper(m, FNS)
    assert len(stepper.live_states) == 2
    obs = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    next_obs = np.array([[1.0, -1.0, -1.0], [-1.0, 1.0, 1.0]])
    actions = np.array([[0.1, 0.2], [0.3, 0.4]])
    ex = stepper.experiences(obs, actions, next_obs)
    assert ex.obs.shape == (4, 3 + 2) and ex.next_obs.shape == (4, 3 + 2)
    rows = []
    for i in range(2):
        for u in stepper.live_states:
            v, r = reference_step(m, int(u), next_obs[i])
            hot_u = [float(u == w) for w in stepper.live_states]
            hot_v = [float(v == w) for w in stepper.live_states]  # zeros once ended
            rows.append(
                (
                    list(obs[i]) + hot_u,
                    list(actions[i]),
                    r,
                    list(next_obs[i]) + hot_v,
                    v in (m.terminal, m.sink),
                )
            )
    for j, (o, a, r, o2, d) in enumerate(rows):
        assert list(ex.obs[j]) == o and list(ex.actions[j]) == a
        assert ex.rewards[j] == pytest.approx(r) and list(ex.next_obs[j]) == o2
        assert ex.done[j] == d
    # step 0 (a holds, c does not) takes q0 forward; step 1 (c holds) loses q0 to the sink
    assert ex.rewards[0] == m.progress_reward and ex.done[2] and ex.rewards[2] == 0.0
