"""Atoms put in one scale for an edge's reward (dirl_cli/predicates/balance.py): the balanced
value holds exactly where the predicate holds and is never larger in size, for any
predicate and any positive factors at most 1; the factors are given only where the spans
are MIXED_SCALES apart."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from dirl_cli.predicates.balance import (
    MIXED_SCALES,
    balanced,
    balanced_interval,
    factors,
    may_balance,
)
from dirl_cli.predicates.bind import compile_pred
from dirl_cli.spec.ast import And, Atom, Const, Not, Or, atoms
from tests.strategies import ATOM_NAMES, preds_st

A, B, C = (Atom(n) for n in ATOM_NAMES)


def _column(i: int):
    return lambda obs: obs[:, i]


FNS = {a: _column(i) for i, a in enumerate((A, B, C))}
DRAWS = {
    "pred": preds_st(max_leaves=8),
    "k": st.lists(st.floats(1e-3, 1.0), min_size=3, max_size=3),  # a factor per atom
    "seed": st.integers(0, 2**31 - 1),
}


@settings(max_examples=300, deadline=None)
@given(**DRAWS)
def test_balanced_keeps_the_sign_and_never_grows(pred, k, seed):
    obs = np.random.default_rng(seed).normal(scale=[0.3, 40.0, 2.0], size=(64, 3))
    f = np.asarray(compile_pred(pred, FNS)(obs))
    scale = {a: kk for a, kk in zip((A, B, C), k, strict=True) if a in set(atoms(pred))}
    g = np.asarray(balanced(pred, FNS, scale)(obs))
    assert ((g > 0) == (f > 0)).all() and ((g < 0) == (f < 0)).all()
    assert (np.abs(g) <= np.abs(f) * (1 + 1e-12)).all()


def test_factors_only_where_the_spans_are_mixed():
    pred = And(A, B)
    assert factors(pred, {A: 0.4, B: 0.4 * MIXED_SCALES * 0.99}) is None
    got = factors(pred, {A: 0.4, B: 40.0})
    assert got == {A: 1.0, B: 0.4 / 40.0}
    # the narrowest positive span sets the scale; a span of 0 keeps its atom as it is
    assert factors(Or(Not(A), And(B, C)), {A: 0.0, B: 2.0, C: 50.0}) == {B: 1.0, C: 2.0 / 50.0}
    assert factors(And(A, C), {A: 0.0, C: 50.0}) is None


def test_may_balance_needs_an_and_or_of_two_atoms():
    assert may_balance(And(A, B)) and may_balance(Not(Or(A, B)))
    assert not may_balance(A) and not may_balance(Not(A))
    assert not may_balance(And(A, A)) and not may_balance(And(A, Const(True)))


def test_a_mixed_and_is_led_by_the_narrow_atom_once_balanced():
    # Reacher's near & slow: distance in metres, speed in rad/s; far from the target and
    # moving, the raw min is the speed's alone, the balanced min the distance's
    near = lambda obs: 0.05 - obs[:, 0]  # noqa: E731
    slow = lambda obs: 2.0 - np.abs(obs[:, 1])  # noqa: E731
    fns = {A: near, B: slow}
    obs = np.array([[0.3, 20.0], [0.1, 20.0], [0.3, 1.0], [0.01, 1.0]])
    raw = compile_pred(And(A, B), fns)(obs)
    assert raw[0] == raw[1]  # the distance does not show
    k = factors(And(A, B), {A: 0.4, B: 40.0})
    g = balanced(And(A, B), fns, k)(obs)
    assert g[1] > g[0] and g[3] > 0 > g[2]


@settings(max_examples=200, deadline=None)
@given(**DRAWS)
def test_the_balanced_interval_holds_every_value(pred, k, seed):
    rng = np.random.default_rng(seed)
    lo_hi = rng.normal(scale=[0.3, 40.0, 2.0], size=(2, 3))
    low, high = lo_hi.min(axis=0), lo_hi.max(axis=0)
    obs = rng.uniform(low, high, size=(200, 3))
    interval = {a: (low[i], high[i]) for i, a in enumerate((A, B, C))}
    scale = dict(zip((A, B, C), k, strict=True))
    lo, hi = balanced_interval(pred, interval, scale)
    g = np.asarray(balanced(pred, FNS, scale)(obs))
    assert (g >= lo - 1e-9).all() and (g <= hi + 1e-9).all()


def test_a_span_that_random_actions_only_jittered_sets_no_scale():
    # an object's coordinate moved by 1e-9 under random actions: as if it did not move
    got = factors(And(A, And(B, C)), {A: 1e-9, B: 0.4, C: 40.0})
    assert got == {B: 1.0, C: 0.4 / 40.0}
    assert factors(And(A, B), {A: 1e-9, B: 0.4}) is None
