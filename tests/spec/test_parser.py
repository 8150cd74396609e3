import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dirl_cli.core.errors import DirlError, SpecSyntaxError
from dirl_cli.spec import parse_predicate, parse_spec, to_text
from dirl_cli.spec.ast import Achieve, And, Atom, Choice, Const, Ensuring, Not, Or, Seq
from tests.strategies import atoms_st, preds_st, specs_st

a, b, c, d, s = (Atom(n) for n in "abcds")


@pytest.mark.parametrize(
    "text, expected",
    [
        ("achieve a", Achieve(a)),
        ("a", Achieve(a)),
        ("a ; b or c ; d", Choice(Seq(Achieve(a), Achieve(b)), Seq(Achieve(c), Achieve(d)))),
        ("a ; b ensuring s", Seq(Achieve(a), Ensuring(Achieve(b), s))),
        ("a ensuring b ensuring c", Ensuring(Ensuring(Achieve(a), b), c)),
        ("a ; b ; c", Seq(Seq(Achieve(a), Achieve(b)), Achieve(c))),
        ("a or b or c", Choice(Choice(Achieve(a), Achieve(b)), Achieve(c))),
        ("!a & b | c", Achieve(Or(And(Not(a), b), c))),
        ("a | b & c", Achieve(Or(a, And(b, c)))),
        ("!!a", Achieve(Not(Not(a)))),
        ("(a ; b) ensuring c", Ensuring(Seq(Achieve(a), Achieve(b)), c)),
        ("achieve (a | b) ensuring !c", Ensuring(Achieve(Or(a, b)), Not(c))),
        ("true ; false", Seq(Achieve(Const(True)), Achieve(Const(False)))),
        (
            "reach(2, 0) # a comment\n ; ObjAt([1.5, -2, 3e-1], goal)",
            Seq(
                Achieve(Atom("reach", (2, 0))),
                Achieve(Atom("ObjAt", ((1.5, -2.0, 0.3), "goal"))),
            ),
        ),
        ("orange or truth", Choice(Achieve(Atom("orange")), Achieve(Atom("truth")))),
    ],
)
def test_parse_examples(text, expected):
    assert parse_spec(text) == expected


def test_positions_are_kept():
    spec = parse_spec("a ;\n  reach(1, 2)")
    assert (spec.second.pred.line, spec.second.pred.col) == (2, 3)


@pytest.mark.parametrize(
    "text, where, words",
    [
        ("reach(2,0) ;", "1:13", "ends too early"),
        ("a ;; b", "1:4", "unexpected `;`"),
        ("a && b", "1:4", "single `&`"),
        ("(a ; b) | c", "1:2", "`|` needs a predicate"),
        ("a ensuring (b ; c)", "1:13", "right side of `ensuring` needs a predicate"),
        ("!(a ; b)", "1:3", "`!` needs a predicate"),
        ("a b", "1:3", "expected an operator"),
        ("reach(1,,2)", "1:9", "expected an argument"),
        ("", "1:1", "empty"),
        ("a ~ b", "1:3", "negation is `!`"),
        ("a ;\n  b ensuring )", "2:14", "unexpected `)`"),
    ],
)
def test_syntax_errors_point_at_the_place(text, where, words):
    with pytest.raises(SpecSyntaxError) as info:
        parse_spec(text, path="task.spectrl")
    msg = str(info.value)
    assert msg.startswith(f"task.spectrl:{where}: ")
    assert words in msg
    assert "^" in msg  # the caret line
    assert "NAME" not in msg and "SEMI" not in msg  # no lark terminal names


def test_parse_predicate_rejects_specs():
    assert parse_predicate("a & !b") == And(a, Not(b))
    with pytest.raises(SpecSyntaxError, match="expected a predicate"):
        parse_predicate("a ; b")


@settings(max_examples=300, suppress_health_check=[HealthCheck.too_slow])
@given(specs_st(pred=preds_st(atom=atoms_st(), max_leaves=4), max_leaves=6))
def test_printer_round_trips(spec):
    text = to_text(spec)
    assert parse_spec(text) == spec, text


@settings(max_examples=200)
@given(preds_st(atom=atoms_st()))
def test_predicate_printer_round_trips(pred):
    assert parse_predicate(to_text(pred)) == pred


_VALID = [
    "((reach(2,0) ensuring avoid(1,0)) or reach(0,2)); reach(2,2)",
    "NearObj; HoldingObj; LiftedObj; ObjAt(goal)",
    "achieve (a | !b & c) ensuring d or e; f",
    "x([1, 2, 3], 4.5, name)",
]
_PIECES = [
    *list("();,|&![]#\n "),
    "or",
    "ensuring",
    "achieve",
    "true",
    "1e",
    "-",
    ".5",
    "~",
    "\t",
    "é",
]


def _edit(text: str, edits: list[tuple[int, str, str]]) -> str:
    for pos, op, piece in edits:
        pos = pos % (len(text) + 1)
        if op == "insert":
            text = text[:pos] + piece + text[pos:]
        elif op == "delete":
            text = text[:pos] + text[pos + 1 :]
        else:
            text = text[:pos] + piece + text[pos + 1 :]
    return text


def edited_texts(min_edits: int = 0):
    """A valid spec text with up to four pieces inserted, deleted or replaced."""
    edit = st.tuples(
        st.integers(0, 80),
        st.sampled_from(["insert", "delete", "replace"]),
        st.sampled_from(_PIECES),
    )
    return st.builds(_edit, st.sampled_from(_VALID), st.lists(edit, min_size=min_edits, max_size=4))


@settings(max_examples=500)
@given(edited_texts(min_edits=1))
def test_fuzz_parser_raises_only_its_own_errors(text):
    try:
        spec = parse_spec(text)
    except SpecSyntaxError as e:
        assert e.line is not None and e.col is not None
        return
    except DirlError:  # pragma: no cover
        raise
    assert parse_spec(to_text(spec)) == spec


@settings(max_examples=200)
@given(st.text(max_size=40))
def test_fuzz_arbitrary_text(text):
    try:
        parse_spec(text)
    except SpecSyntaxError:
        pass


def test_deep_parentheses_parse_without_recursion():
    # parentheses add no AST level: 5,000 of them are `a`, built without Python recursion
    text = "(" * 5000 + "a" + ")" * 5000
    assert parse_spec(text) == parse_spec("a")


def test_deep_nesting_is_the_located_limit_error_not_a_crash():
    from dirl_cli.core.limits import SPEC_MAX_DEPTH

    # 5,000 nested negations: refused at the first node past the depth limit, not RecursionError
    text = "!(" * 5000 + "a" + ")" * 5000
    with pytest.raises(SpecSyntaxError) as err:
        parse_spec(text, path="deep.spectrl")
    e = err.value
    assert f"nests more than {SPEC_MAX_DEPTH} levels deep" in str(e)
    # the first `!` is level 1, so the next `!` after SPEC_MAX_DEPTH of them (2 characters each)
    assert (e.path, e.line, e.col) == ("deep.spectrl", 1, 2 * SPEC_MAX_DEPTH + 1)
    ok = "!(" * (SPEC_MAX_DEPTH - 1) + "a" + ")" * (SPEC_MAX_DEPTH - 1)  # exactly at the limit
    assert parse_spec(ok) is not None


@settings(max_examples=100)
@given(specs_st(pred=preds_st(atom=atoms_st(), max_leaves=3), max_leaves=4))
def test_rebuild_maps_atoms_and_positions(spec):
    from dirl_cli.spec.ast import Const, atoms, rebuild

    assert rebuild(spec) == spec
    moved = rebuild(spec, pos=lambda n: {"line": 7, "col": 9})
    assert moved == spec and (moved.line, moved.col) == (7, 9)
    gone = rebuild(spec, leaf=lambda a: Const(True) if isinstance(a, Atom) else a)
    assert atoms(gone) == []
