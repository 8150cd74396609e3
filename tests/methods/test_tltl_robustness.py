"""TLTL robustness: equal to the reference's interval recursion, and > 0 exactly when the
trajectory satisfies the spec.

What is compared. ``semantics.monitor(spec, trace)[j]`` is "s_0 .. s_j satisfies the
spec" in the paper's finite semantics (``ensuring`` over every state of the interval, the
second part of ``;`` from the state after the first part's end); the robustness of the
prefix [0, j] must be > 0 exactly then, for every j (so also for the whole trajectory).
Values are drawn nonzero: at 0, ``!b`` has quantitative value -0, not > 0, although the
Boolean ``!b`` holds (a property of the predicate semantics, not of the recursion).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from dirl_cli.methods.tltl_robustness import (
    prefix_robustness,
    robustness,
    trajectory_robustness,
)
from dirl_cli.spec import parse_spec
from dirl_cli.spec.ast import Achieve, Choice, Ensuring, Seq, atoms
from dirl_cli.spec.semantics import monitor as boolean_monitor
from dirl_cli.spec.semantics import quantitative
from dirl_cli.task.config import load_task
from tests.methods.test_spectrl_monitor import nonzero_values
from tests.strategies import specs_st, traces_st


def reference_dp(spec, values, i, j):
    """The reference's recursion over intervals, literally (O(L^3))."""
    if isinstance(spec, Achieve):
        return quantitative(spec.pred, values)[i : j + 1].max()
    if isinstance(spec, Ensuring):
        return min(
            reference_dp(spec.spec, values, i, j), quantitative(spec.pred, values)[i : j + 1].min()
        )
    if isinstance(spec, Seq):
        return max(
            (
                min(
                    reference_dp(spec.first, values, i, k),
                    reference_dp(spec.second, values, k + 1, j),
                )
                for k in range(i, j)
            ),
            default=-np.inf,
        )
    if isinstance(spec, Choice):
        return max(reference_dp(spec.left, values, i, j), reference_dp(spec.right, values, i, j))
    raise TypeError(spec)


def run(spec, values):
    L = len(next(iter(values.values())))
    return prefix_robustness(spec, lambda p: quantitative(p, values, L)[None], 1, L)[0]


@settings(max_examples=300, deadline=None)
@given(specs_st(max_leaves=5), traces_st(max_len=8), st.integers(0, 2**31))
def test_positive_iff_the_prefix_satisfies(spec, trace, seed):
    values = nonzero_values(trace, seed)
    r = run(spec, values)
    signs = {k: v > 0 for k, v in values.items()}
    np.testing.assert_array_equal(r > 0, boolean_monitor(spec, signs))


@settings(max_examples=150, deadline=None)
@given(specs_st(max_leaves=4), traces_st(max_len=6), st.integers(0, 2**31))
def test_equals_the_interval_recursion(spec, trace, seed):
    values = nonzero_values(trace, seed)
    r = run(spec, values)
    expect = [reference_dp(spec, values, 0, j) for j in range(len(r))]
    np.testing.assert_array_equal(r, expect)


def test_batched_rows_are_independent():
    rng = np.random.default_rng(0)
    spec = parse_spec("((a ensuring !c) or b) ; c")
    vals = {x: rng.normal(size=(5, 9)) for x in atoms(spec)}
    both = robustness(spec, lambda p: quantitative(p, vals), 5, 9)
    for r in range(5):
        one = {k: v[r] for k, v in vals.items()}
        assert both[r] == run(spec, one)[-1]


def test_speed_rooms9_phi5():
    """60 rollouts of 70 steps of 9-rooms phi5: well under the time of the rollouts."""
    from dirl_cli.lifecycle.train import bind_task

    root = Path(__file__).resolve().parents[2]
    bound = bind_task(load_task(root / "specs/rooms9/phi5.yaml"))
    traj = np.random.default_rng(0).uniform(0, 28, size=(60, 71, 2))
    trajectory_robustness(bound.task.spec, bound.pred_fn, traj)
    t0 = time.perf_counter()
    for _ in range(10):
        trajectory_robustness(bound.task.spec, bound.pred_fn, traj)
    assert (time.perf_counter() - t0) / 10 < 0.05
