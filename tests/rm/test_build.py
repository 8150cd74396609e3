"""The compiled reward machine against the Boolean semantics of SPECTRL."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from dirl_cli.rm import LOOP, LOSS, PROGRESS, compile_machine
from dirl_cli.rm.boolean import cube_holds
from dirl_cli.spec import parse_spec
from dirl_cli.spec.ast import Atom
from dirl_cli.spec.semantics import monitor
from tests.strategies import ATOM_NAMES, specs_st, traces_st

ATOMS = [Atom(n) for n in ATOM_NAMES]


def letters(machine, trace):
    n = len(next(iter(trace.values())))
    return [machine.letter(a for a in trace if trace[a][j]) for j in range(n)]


def all_letters(machine):
    return range(1 << len(machine.atoms))


def test_deterministic_and_complete_on_every_state():
    m = compile_machine(parse_spec("((a ensuring !c) or b); c; (a ensuring b)"))
    for u in range(m.n_states):
        for x in all_letters(m):
            hits = [t for t in m.outgoing(u) if any(cube_holds(c, x) for c in t.guard)]
            assert len(hits) == 1, (u, x, hits)


@settings(max_examples=500, deadline=None)
@given(specs_st(), traces_st(min_len=1, max_len=8))
def test_terminal_exactly_when_a_prefix_satisfies(spec, trace):
    m = compile_machine(spec)
    states = m.run(letters(m, trace))
    accepted_by = np.logical_or.accumulate(monitor(spec, trace))
    reached = np.array([u == m.terminal for u in states])
    assert list(reached) == list(accepted_by)


@settings(max_examples=200, deadline=None)
@given(specs_st(), traces_st(min_len=1, max_len=5), st.data())
def test_sink_exactly_when_no_continuation_can_satisfy(spec, trace, data):
    """In the sink no continuation satisfies the spec; outside it, the machine's own
    shortest path to the terminal state is a continuation that does."""
    m = compile_machine(spec)
    prefix = letters(m, trace)
    u = m.run(prefix)[-1] if prefix else m.initial
    if u == m.sink:
        tail = data.draw(traces_st(min_len=1, max_len=6))
        full = {a: np.concatenate([trace[a], tail[a]]) for a in ATOMS}
        assert not monitor(spec, full).any()
    elif u != m.terminal:
        assert m.distance[u] is not None
        word = _shortest_word(m, u)
        full = {
            a: np.concatenate(
                [
                    trace[a],
                    [bool(x >> m.atoms.index(a) & 1) if a in m.atoms else False for x in word],
                ]
            )
            for a in ATOMS
        }
        assert monitor(spec, full).any()


def _shortest_word(m, u):
    word = []
    while u != m.terminal:
        t = next(t for t in m.outgoing(u) if m.distance[t.dst] == m.distance[u] - 1)
        c = t.guard[0]
        word.append(c[0])  # the cube's positive atoms, the rest false
        u = t.dst
    return word


@settings(max_examples=300, deadline=None)
@given(specs_st())
def test_machine_shape_invariants(spec):
    m = compile_machine(spec)
    pairs = [(t.src, t.dst) for t in m.transitions]
    assert len(pairs) == len(set(pairs))
    for u in range(m.n_states):
        kinds = {t.kind for t in m.outgoing(u)}
        if u in (m.terminal, m.sink):
            assert [(t.dst, t.kind) for t in m.outgoing(u)] == [(u, LOOP)]
            assert m.targets[u] is None
        else:
            # every live state can make progress, and its loop reward has a target
            assert PROGRESS in kinds and m.targets[u] is not None
    for t in m.transitions:
        if t.dst == m.sink and t.src != m.sink:
            assert t.kind == LOSS
        if t.dst == m.terminal and t.src != m.terminal:
            assert t.kind == PROGRESS


def test_limits_are_clean_errors(monkeypatch):
    import pytest

    from dirl_cli.core.errors import DirlError
    from dirl_cli.rm import build

    spec = parse_spec("((a ensuring !c) or b); c; (a ensuring b)")
    with pytest.raises(ValueError, match="finite"):
        compile_machine(spec, progress_reward=float("nan"))
    monkeypatch.setattr(build, "MAX_STATES", 2)
    with pytest.raises(DirlError, match="more than 2 states"):
        compile_machine(spec)


def _work(spec) -> int:
    """Counted work units of one compilation."""
    from dirl_cli.rm import build

    seen = []

    class Counting(build._Budget):
        def __init__(self):
            super().__init__()
            seen.append(self)

    real, build._Budget = build._Budget, Counting
    try:
        compile_machine(spec)
    finally:
        build._Budget = real
    return seen[0].work


def test_shipped_machines_are_unchanged():
    """Every shipped task's machine is the one the first (unbudgeted) compiler built,
    recorded in tests/rm/data/shipped_machines.json, but for the reward of a loss edge into
    a live state (that state's loop reward since the violation penalty, issue 20; checked
    equal in everything else when the record was updated) and ``sink_reward`` (0 here: a
    method sets it)."""
    import json
    from pathlib import Path

    from dirl_cli.spec.printer import to_text
    from dirl_cli.task.catalog import shipped_tasks
    from dirl_cli.task.config import load_task

    want = json.loads((Path(__file__).parent / "data" / "shipped_machines.json").read_text())
    tasks = shipped_tasks()
    assert sorted(want) == sorted(tasks)
    for name, path in tasks.items():
        spec = load_task(path).spec
        assert to_text(spec) == want[name]["spec"]
        assert compile_machine(spec).to_json() == want[name]["machine"], name


def test_a_choice_of_many_targets_stops_at_the_terminal_state():
    # a cube with one target true is terminal: n + 1 cubes, not 2^n (and n^2 state pairs)
    spec = parse_spec(" or ".join(f"achieve a{i}" for i in range(40)))
    m = compile_machine(spec)
    assert (m.n_states, m.terminal, m.sink) == (2, 1, None)
    assert _work(spec) < 20_000


def test_a_sequence_costs_about_quadratic_work_at_most():
    def seq(n):
        return parse_spec("; ".join(f"achieve r{i % 3}" for i in range(n)))

    w24, w48, w96 = (_work(seq(n)) for n in (24, 48, 96))
    assert compile_machine(seq(96)).n_states == 97
    assert w48 < 4.5 * w24 and w96 < 4.5 * w48, (w24, w48, w96)
    assert w96 < 400_000


def test_a_sequence_costs_about_linear_work():
    # a later stage answers an earlier one's letters by its own loop: O(1) pairs per set
    shapes = [
        lambda n: "; ".join(f"achieve r{i % 3}" for i in range(n)),
        lambda n: "; ".join(f"(achieve r{i % 3} ensuring s)" for i in range(n)),
        lambda n: "(" + "; ".join(f"achieve r{i % 3}" for i in range(n)) + ") ensuring s",
    ]
    for shape in shapes:
        w24, w48, w96 = (_work(parse_spec(shape(n))) for n in (24, 48, 96))
        assert w48 < 2.2 * w24 and w96 < 2.2 * w48, (shape(3), w24, w48, w96)
        assert w96 < 10_000, (shape(3), w96)


def test_a_machine_beyond_the_budget_is_a_located_error(tmp_path):
    import time

    import pytest

    from dirl_cli.core.errors import DirlError, SpecError

    text = "; ".join(f"(achieve r{i} ensuring a{i})" for i in range(7))
    spec = parse_spec(text, path=tmp_path / "x.spectrl")
    t0 = time.process_time()
    with pytest.raises(SpecError) as e:
        compile_machine(spec, path=tmp_path / "x.spectrl", source=text)
    assert time.process_time() - t0 < 10
    msg = str(e.value)
    assert msg.startswith(f"{tmp_path / 'x.spectrl'}:1:1: `r0 ensuring a0 ; r1 ensuring a1")
    assert "more than 1,000,000 steps of work" in msg and "--method dirl" in msg
    # the smallest part that is too large is named, with its place when there is no file
    inner = parse_spec("achieve z; (" + text + ")")
    with pytest.raises(DirlError, match=r"^`r0 ensuring a0 ; r1 .* at line 1 col 13: "):
        compile_machine(inner)

    def balanced(lo, hi):
        return (
            f"a{lo}"
            if hi == lo + 1
            else f"({balanced(lo, (lo + hi) // 2)} | {balanced((lo + hi) // 2, hi)})"
        )

    many = parse_spec(balanced(0, 600))
    with pytest.raises(DirlError, match="more than 512 distinct atoms"):
        compile_machine(many)
