"""An edge split into legs through waypoints: a trajectory that satisfies the split graph
satisfies the spec (and its graph), on random specs, waypoints and traces; the spec's graph
comes back from a saved split graph."""

import itertools

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dirl_cli.graph import Always, Then, build_graph
from dirl_cli.graph.legs import describe, legs, split_edges, without_legs
from dirl_cli.graph.semantics import graph_satisfied
from dirl_cli.spec import parse_spec
from dirl_cli.spec.ast import Atom
from dirl_cli.spec.semantics import satisfies
from tests.strategies import ATOM_NAMES, preds_st, specs_st, traces_st

WAY = [Atom("w"), Atom("v")]  # waypoint atoms the spec does not have
ALL = [*(Atom(n) for n in ATOM_NAMES), *WAY]


@st.composite
def split_st(draw):
    """(spec, its graph, the graph with some edges split through random waypoints)."""
    spec = draw(specs_st(max_leaves=4))
    g = build_graph(spec)
    way = st.lists(preds_st(st.sampled_from(ALL), max_leaves=2), min_size=1, max_size=3)
    chosen = draw(st.lists(st.sampled_from(g.edges), unique=True, max_size=len(g.edges)))
    return spec, g, split_edges(g, [(e, draw(way)) for e in chosen])


@settings(max_examples=400, suppress_health_check=[HealthCheck.too_slow])
@given(split_st(), traces_st(atoms=ALL, max_len=6))
def test_a_trajectory_satisfying_the_legs_satisfies_the_edge(split, trace):
    """Soundness: every trajectory the split graph accepts satisfies the spec (and so the
    spec's graph, appendix A's lemma): the legs never change what the task means."""
    spec, g, refined = split
    if graph_satisfied(refined, trace):
        assert graph_satisfied(g, trace)
        assert satisfies(spec, trace)


@settings(max_examples=200, suppress_health_check=[HealthCheck.too_slow])
@given(split_st())
def test_the_spec_graph_comes_back_from_a_saved_split_graph(split):
    _spec, g, refined = split
    assert without_legs(refined.to_json()) == g.to_json()
    assert without_legs(g.to_json()) == g.to_json()  # no legs: unchanged
    ways = legs(refined)
    assert len(refined.vertices) == len(g.vertices) + sum(map(len, ways.values()))
    for key, ws in ways.items():  # each split edge: a chain through its waypoints, in order
        src, dst = map(int, key.split("-"))
        chain = [src, *ws, dst]
        old = g.edge(src, dst)
        for a, b in itertools.pairwise(chain):
            e = refined.edge(a, b)
            last = b == dst
            want = (
                old.safety if last or isinstance(old.safety, Always) else Always(old.safety.first)
            )
            assert e.safety == want
    order = refined.topological()  # waypoints are numbered last, yet come in order
    assert sorted(order) == [v.id for v in refined.vertices]
    assert all(order.index(e.src) < order.index(e.dst) for e in refined.edges)
    assert g.topological() == [v.id for v in g.vertices]  # a spec's graph: its own ids
    kept = {e.key for e in g.edges} - set(ways)
    assert kept <= {e.key for e in refined.edges}  # every other edge keeps its key


def test_then_edge_keeps_b1_before_its_last_leg():
    g = build_graph(parse_spec("achieve a; achieve b ensuring c"))
    e = next(e for e in g.edges if isinstance(e.safety, Then))
    r = split_edges(g, [(e, [Atom("w")])])
    (w,) = legs(r)[e.key]
    assert r.edge(e.src, w).safety == Always(e.safety.first)
    assert r.edge(w, e.dst).safety == e.safety
    (line,) = describe(r)
    assert f"u{e.src} -> u{w} -> u{e.dst}" in line and "`w`" in line


def test_a_damaged_saved_graph_matches_no_task():
    g = build_graph(parse_spec("achieve a"))
    data = split_edges(g, [(g.edges[0], [Atom("w")])]).to_json()
    data["edges"] = [e for e in data["edges"] if e["src"] == 0]  # the last leg cut off
    assert without_legs(data) != g.to_json()
