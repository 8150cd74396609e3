import numpy as np
from hypothesis import given, settings

from dirl_cli.spec import parse_spec
from dirl_cli.spec.ast import And, Atom, Const, Not, Or
from dirl_cli.spec.semantics import holds, monitor, quantitative, satisfied_by_prefix, satisfies
from tests.reference import sat
from tests.strategies import preds_st, specs_st, traces_st

a, b, c = Atom("a"), Atom("b"), Atom("c")


def tr(**cols):
    return {Atom(k): np.array(v, dtype=bool) for k, v in cols.items()}


def test_examples_from_the_definitions():
    t = tr(a=[0, 1, 0, 0], b=[0, 0, 1, 0], c=[1, 1, 1, 0])
    assert satisfies(parse_spec("a"), t)
    assert satisfies(parse_spec("a ; b"), t)
    assert not satisfies(parse_spec("b ; a"), t)
    # the second part of a sequence starts at the state after the first part ends
    t2 = tr(a=[0, 1, 0], b=[0, 1, 0], c=[1, 1, 1])
    assert not satisfies(parse_spec("a ; b"), t2)
    # ensuring looks at every state up to the end
    assert not satisfies(parse_spec("a ensuring c"), t)
    assert satisfied_by_prefix(parse_spec("a ensuring c"), t)
    assert list(monitor(parse_spec("a ensuring c"), t)) == [False, True, True, False]


def test_quantitative_semantics():
    vals = {a: np.array([1.0, -2.0]), b: np.array([0.5, 3.0])}
    np.testing.assert_allclose(quantitative(And(a, b), vals), [0.5, -2.0])
    np.testing.assert_allclose(quantitative(Or(a, b), vals), [1.0, 3.0])
    np.testing.assert_allclose(quantitative(Not(a), vals), [-1.0, 2.0])
    assert quantitative(Const(True), vals)[0] > 0 and quantitative(Const(False), vals)[0] < 0


@settings(max_examples=300)
@given(preds_st(), traces_st())
def test_boolean_is_the_sign_of_quantitative(pred, trace):
    rng = np.random.default_rng(0)
    values = {
        k: np.where(v, rng.uniform(0.1, 2, len(v)), -rng.uniform(0.0, 2, len(v)))
        for k, v in trace.items()
    }
    np.testing.assert_array_equal(quantitative(pred, values) > 0, holds(pred, trace))


@settings(max_examples=400)
@given(specs_st(), traces_st())
def test_monitor_matches_the_definitions(spec, trace):
    n = len(next(iter(trace.values())))
    got = monitor(spec, trace)
    want = [sat(spec, trace, 0, t) for t in range(n)]
    assert list(got) == want
