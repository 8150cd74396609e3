"""The search on fake costs: no torch, no simulator."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dirl_cli.core.stats import wilson_interval
from dirl_cli.graph import build_graph
from dirl_cli.planning.dijkstra import SearchEvents, edge_cost, search
from dirl_cli.spec import parse_spec
from tests.strategies import specs_st

FIG1 = build_graph(parse_spec("((reach(2,0) ensuring avoid(1,0)) or reach(0,2)); reach(2,2)"))


def fake(probs):
    calls = []

    def p(edge, path):
        calls.append((edge.key, tuple(e.key for e in path)))
        return probs[edge.key]

    return p, calls


def test_non_greedy_choice_wins():
    # the greedy first step (0-2, p=0.9) is a dead end; the hard edge 0-1 leads on
    p, calls = fake({"0-1": 0.5, "0-2": 0.9, "1-3": 0.9, "2-3": 0.0})
    res = search(FIG1, p)
    assert res.found and res.path == [0, 1, 3]
    assert math.isclose(res.cost, -math.log(0.5) - math.log(0.9))
    # lazy: each edge trained when its source is popped, from the best path to it
    assert calls == [("0-1", ()), ("0-2", ()), ("2-3", ("0-2",)), ("1-3", ("0-1",))]


def test_stops_at_first_final_and_skips_needless_edges():
    p, calls = fake({"0-1": 0.2, "0-2": 0.99, "1-3": 0.99, "2-3": 0.99})
    res = search(FIG1, p)
    assert res.path == [0, 2, 3]
    # vertex 1 (cost -log 0.2 = 1.6) is never popped: 1-3 is never trained
    assert "1-3" not in [k for k, _ in calls]


def test_no_final_reachable():
    p, _ = fake({"0-1": 0.0, "0-2": 0.7, "1-3": 0.9, "2-3": 0.0})
    res = search(FIG1, p)
    assert not res.found and res.path == []
    assert res.probabilities == {"0-1": 0.0, "0-2": 0.7, "2-3": 0.0}


def test_events_and_ties_are_deterministic():
    seen = []

    class Ev(SearchEvents):
        def vertex_popped(self, u, cost, path, queue):
            seen.append(u)

    p, _ = fake({"0-1": 0.5, "0-2": 0.5, "1-3": 0.5, "2-3": 0.5})
    res = search(FIG1, p, Ev())
    assert res.path == [0, 1, 3] and seen == [0, 1, 2, 3]


def test_edge_cost():
    assert edge_cost(1.0) == 0.0 and edge_cost(0.0) == math.inf
    with pytest.raises(ValueError):
        edge_cost(1.5)


@settings(max_examples=150)
@given(specs_st(max_leaves=5), st.randoms(use_true_random=False))
def test_search_finds_the_cheapest_path_on_fixed_costs(spec, rnd):
    """With costs fixed in advance, the lazy search equals brute-force shortest path."""
    g = build_graph(spec)
    probs = {e.key: rnd.choice([0.0, 0.1, 0.5, 0.9, 1.0]) for e in g.edges}
    res = search(g, lambda e, path: probs[e.key])

    best = math.inf

    def dfs(u, c):
        nonlocal best
        if u in g.finals:
            best = min(best, c)
        for e in g.outgoing(u):
            dfs(e.dst, c + edge_cost(probs[e.key]))

    dfs(g.initial, 0.0)
    if math.isinf(best):
        assert not res.found
    else:
        assert res.found and math.isclose(res.cost, best, abs_tol=1e-12)
        assert res.path[0] == g.initial and res.path[-1] in g.finals


def test_wilson_interval():
    lo, hi = wilson_interval(50, 100)
    assert 0.40 < lo < 0.41 and 0.59 < hi < 0.60
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == 1.0


def test_prefetch_is_told_exactly_the_edges_asked_next_in_order():
    """`--workers` trains what prefetch announces: it must be what the search then asks for."""
    p, calls = fake({"0-1": 0.5, "0-2": 0.9, "1-3": 0.9, "2-3": 0.0})
    told = []
    res = search(
        FIG1,
        p,
        prefetch=lambda edges, path: told.append(
            [(e.key, tuple(x.key for x in path)) for e in edges]
        ),
    )
    assert res.path == [0, 1, 3]
    assert [c for batch in told for c in batch] == calls  # same edges, same paths, same order
    assert [len(b) for b in told] == [2, 1, 1]  # siblings of u0 announced together
