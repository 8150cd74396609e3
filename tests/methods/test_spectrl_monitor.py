"""The SPECTRL task monitor against the Boolean semantics of ``spec/semantics.py``.

What is tested, and why it is the right statement. The monitor is nondeterministic: while
reading s_0 .. s_t it may stay in a state although an out-edge is enabled (``achieve b``
may end later than the first state where b holds; a sequence may switch to its second
part at any admissible point). So correctness is: for every t,

    some run of the monitor over s_0 .. s_t ends in a final state with rho > 0
        <=>  s_0 .. s_t satisfies the spec (``semantics.monitor(spec, trace)[t]``).

"Some run" is computed exactly by following every enabled edge from every reachable
configuration (state, registers) (:meth:`TaskMonitor.expand`). Predicate values are drawn
nonzero: at value 0 the quantitative ``!b`` (= -0) is not > 0 although the Boolean ``!b``
holds, a mismatch of the predicate semantics, not of the monitor.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dirl_cli.methods.spectrl_monitor import ShapedReward, TaskMonitor
from dirl_cli.spec import parse_spec
from dirl_cli.spec.ast import atoms
from dirl_cli.spec.semantics import monitor as boolean_monitor
from dirl_cli.spec.semantics import quantitative
from dirl_cli.task.config import load_task
from tests.strategies import specs_st, traces_st

ROOT = Path(__file__).resolve().parents[2]
PAPER_SPECS = sorted((ROOT / "specs" / "rooms9").glob("phi*.yaml")) + sorted(
    (ROOT / "specs" / "rooms16-open").glob("phi*.yaml")
)


def nonzero_values(trace, seed: int):
    """Float values with the signs of a Boolean trace, never 0."""
    rng = np.random.default_rng(seed)
    return {
        k: np.where(v, rng.uniform(0.05, 3, len(v)), -rng.uniform(0.05, 3, len(v)))
        for k, v in trace.items()
    }


def pred_table(mon: TaskMonitor, values) -> np.ndarray:
    """(L, P) clipped predicate values, through the monitor's own reader."""
    n = len(next(iter(values.values())))
    t = np.arange(n, dtype=np.float64)[:, None]

    def fn(p):
        q = quantitative(p, values, n)
        return lambda obs: q[obs[:, 0].astype(int)]

    return mon.pred_values(fn, t)


def some_run_accepts(mon: TaskMonitor, pv: np.ndarray) -> np.ndarray:
    """A[t]: some run over s_0 .. s_t ends final with rho > 0 (every choice followed)."""
    q, v = mon.start(1)
    out = []
    for t in range(len(pv)):
        q, v, _ = mon.expand(q, v, np.repeat(pv[t][None], len(q), axis=0))
        uniq = np.unique(np.concatenate([q[:, None].astype(float), v], axis=1), axis=0)
        q, v = uniq[:, 0].astype(np.int64), uniq[:, 1:]
        out.append(bool((mon.final_reward(q, v) > 0).any()))
    return np.array(out)


def check(spec, trace, seed):
    values = nonzero_values(trace, seed)
    mon = TaskMonitor(spec, bound=10.0)
    pv = pred_table(mon, values)
    signs = {k: v > 0 for k, v in values.items()}
    expected = boolean_monitor(spec, signs, len(pv))
    np.testing.assert_array_equal(some_run_accepts(mon, pv), expected)
    return mon, pv, expected


@settings(max_examples=300, deadline=None)
@given(specs_st(max_leaves=5), traces_st(max_len=7), st.integers(0, 2**31))
def test_some_run_accepts_iff_the_prefix_satisfies(spec, trace, seed):
    check(spec, trace, seed)


@pytest.mark.parametrize("path", PAPER_SPECS, ids=lambda p: f"{p.parent.name}/{p.stem}")
@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_paper_specs(path, data):
    spec = load_task(path).spec
    trace = data.draw(traces_st(atoms=atoms(spec), max_len=8))
    check(spec, trace, data.draw(st.integers(0, 2**31)))


@settings(max_examples=200, deadline=None)
@given(specs_st(max_leaves=5), traces_st(max_len=7), st.integers(0, 2**31))
def test_every_single_run_is_sound_and_shaped_reward_is_positive_iff_it_accepts(spec, trace, seed):
    """A run driven by arbitrary edge scores accepts only satisfying prefixes, and the shaped
    reward (taken after each prefix) is > 0 exactly when that run accepts."""
    mon, pv, expected = check(spec, trace, seed)
    rng = np.random.default_rng(seed)
    n = 16
    shaped = ShapedReward(mon, n)
    for t in range(len(pv)):
        shaped.observe(np.repeat(pv[t][None], n, axis=0), rng.normal(size=(n, mon.max_out)))
        acc = shaped.accepted()
        assert not (acc & ~expected[t]).any()
        np.testing.assert_array_equal(shaped.reward() > 0, acc)


def test_achieve_reads_every_state_including_the_last():
    spec = parse_spec("a ; b")
    mon = TaskMonitor(spec)
    a, b = atoms(spec)
    values = {a: np.array([-1.0, 2.0, -1.0]), b: np.array([-1.0, -1.0, 0.5])}
    pv = pred_table(mon, values)
    shaped = ShapedReward(mon, 1)
    for t in range(3):
        shaped.observe(pv[t][None])  # no scores: progress edges first
    assert shaped.accepted()[0]
    assert shaped.reward()[0] == pytest.approx(0.5)  # min(b at the end, a when it held)


def test_scores_choose_the_branch():
    spec = parse_spec("a or b")
    mon = TaskMonitor(spec)
    a, b = atoms(spec)
    pv = pred_table(mon, {a: np.array([1.0]), b: np.array([2.0])})
    q0, v0 = mon.start(1)
    slots = mon.out[q0[0]]
    for k, e in enumerate(slots):
        if e < 0:
            continue
        scores = np.full((1, mon.max_out), -1.0)
        scores[0, k] = 1.0
        q, _, taken = mon.step(q0, v0, pv, scores)
        assert taken[0] == e and q[0] == mon.edges[e].dst


def test_shaped_reward_ranks_progress():
    """Not accepted: the deeper monitor state and the closer state score higher."""
    spec = parse_spec("a ; b")
    mon = TaskMonitor(spec, bound=10.0)
    a, b = atoms(spec)
    rewards = []
    for a_vals, b_vals in [
        ([-3.0, -2.0], [-5.0, -5.0]),
        ([-3.0, -1.0], [-5.0, -5.0]),
        ([1.0, -1.0], [-5.0, -4.0]),
    ]:
        pv = pred_table(mon, {a: np.array(a_vals), b: np.array(b_vals)})
        shaped = ShapedReward(mon, 1)
        for t in range(2):
            shaped.observe(pv[t][None])
        rewards.append(shaped.reward()[0])
    assert rewards[0] < rewards[1] < rewards[2] <= 0
