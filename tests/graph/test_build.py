import json

from hypothesis import HealthCheck, given, settings

from dirl_cli.graph import Always, Then, build_graph
from dirl_cli.graph.dot import to_dot
from dirl_cli.graph.semantics import graph_satisfied
from dirl_cli.spec import parse_spec
from dirl_cli.spec.ast import size
from dirl_cli.spec.semantics import satisfies
from tests.strategies import specs_st, traces_st

FIG1 = "((reach(2,0) ensuring avoid(1,0)) or reach(0,2)); reach(2,2)"


def test_figure_1_graph():
    g = build_graph(parse_spec(FIG1))
    data = g.to_json()
    assert [v["region"] for v in data["vertices"]] == [
        "true",
        "reach(2, 0) & avoid(1, 0)",
        "reach(0, 2)",
        "reach(2, 2)",
    ]
    assert data["initial"] == 0 and data["finals"] == [3]
    assert [(e["src"], e["dst"], e["safety"]) for e in data["edges"]] == [
        (0, 1, "avoid(1, 0)"),
        (0, 2, "true"),
        (1, 3, "avoid(1, 0) then true"),
        (2, 3, "true then true"),
    ]
    json.dumps(data)


def test_dot_is_stable_and_marks_finals():
    g = build_graph(parse_spec(FIG1))
    dot = to_dot(g)
    assert dot == to_dot(build_graph(parse_spec(FIG1)))
    assert "start -> u0;" in dot and "style=invis" in dot
    assert "u3 [shape=doublecircle" in dot
    assert "safe: avoid(1, 0)" in dot


def _is_dag_with_one_initial(g):
    indeg = {v.id: 0 for v in g.vertices}
    for e in g.edges:
        indeg[e.dst] += 1
        assert e.src < e.dst  # ids are a topological order
    assert [u for u, d in indeg.items() if d == 0] == [g.initial]


@settings(max_examples=300, suppress_health_check=[HealthCheck.too_slow])
@given(specs_st(max_leaves=6))
def test_graph_shape_properties(spec):
    g = build_graph(spec)
    assert len(g.vertices) <= size(spec) + 1
    _is_dag_with_one_initial(g)
    assert g.finals and g.initial not in g.finals
    for e in g.edges:
        # lemma "g_property": edges out of u0 are Z_b, every safe set has one of two forms
        assert isinstance(e.safety, Always | Then)
        if e.src == g.initial:
            assert isinstance(e.safety, Always)
    assert len({(e.src, e.dst) for e in g.edges}) == len(g.edges)


@settings(max_examples=400, suppress_health_check=[HealthCheck.too_slow])
@given(specs_st(max_leaves=5), traces_st(max_len=6))
def test_trace_satisfies_spec_iff_it_satisfies_the_graph(spec, trace):
    """The first lemma of the paper's appendix A, on random specs and finite traces."""
    g = build_graph(spec)
    assert satisfies(spec, trace) == graph_satisfied(g, trace)


def test_sixteen_rooms_edge_counts():
    seg1 = "(reach(2,0) ensuring avoid(1,0)) or reach(0,2)"
    phis = [seg1]
    phis.append(f"({phis[-1]}); reach(2,2)")
    phis.append(f"({phis[-1]}); (reach(2,1) or reach(3,2)); reach(3,1)")
    phis.append(f"({phis[-1]}); (reach(1,1) or reach(3,3)); (reach(1,3) ensuring avoid(2,3))")
    phis.append(f"({phis[-1]}); (reach(1,1) or reach(0,3)); reach(0,1)")
    assert [len(build_graph(parse_spec(p)).edges) for p in phis] == [2, 4, 8, 12, 16]
