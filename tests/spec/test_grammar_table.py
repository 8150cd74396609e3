"""The shipped parse table (``dirl_cli/spec/grammar_table.json``) is the grammar's parser:
written from this grammar by this lark, and parsing every text as a parser built from the
grammar does (the same AST, positions included, or the same located error)."""

from __future__ import annotations

import json
from importlib import resources
from types import SimpleNamespace

from hypothesis import given, settings

from dirl_cli.core.errors import SpecSyntaxError
from dirl_cli.spec import parser
from tests.spec.test_parser import edited_texts

REWRITE = "python -c 'from dirl_cli.spec.parser import write_grammar_table as w; w()'"


def _shipped() -> dict:
    text = resources.files("dirl_cli.spec").joinpath(parser.TABLE_FILE).read_text("utf-8")
    return json.loads(text)


def test_the_shipped_table_is_written_from_this_grammar_and_lark():
    assert _shipped()["key"] == parser._table_key(parser._grammar()), (
        f"grammar.lark or lark changed since {parser.TABLE_FILE} was written: {REWRITE}"
    )
    # and loading it gives a parser that was not built here (lark's mark for a loaded one)
    assert parser._lark.__wrapped__().source_path == "<deserialized>"


def test_a_table_written_for_another_grammar_or_lark_is_not_used(monkeypatch):
    monkeypatch.setattr(parser, "_table_key", lambda grammar: {"lark": "0.0"})
    assert parser._lark.__wrapped__().source_path != "<deserialized>"


def test_a_damaged_table_is_not_used(tmp_path, monkeypatch):
    """A table with the right key whose data is damaged: the parser is built from the grammar,
    never a traceback from lark's loader."""
    good = _shipped()
    (tmp_path / "grammar.lark").write_text(parser._grammar(), encoding="utf-8")
    monkeypatch.setattr(parser, "resources", SimpleNamespace(files=lambda package: tmp_path))
    for data, memo in [({}, good["memo"]), (good["data"], {}), ("x", 3), ([[[[]]]], None)]:
        table = {"key": good["key"], "data": data, "memo": memo}
        (tmp_path / parser.TABLE_FILE).write_text(json.dumps(table), encoding="utf-8")
        lark = parser._lark.__wrapped__()
        assert lark.source_path != "<deserialized>"
        assert _outcome("achieve reach(1, 0)", lark)[0] == "ok"


_BUILT = parser._build(parser._grammar())


def _outcome(text: str, lark) -> tuple:
    """What parsing ``text`` with the parser ``lark`` gives: the AST with every node's
    position, or the located error's text."""
    saved = parser._lark
    parser._lark = lambda: lark
    try:
        spec = parser.parse_spec(text, path="t.spectrl")
    except SpecSyntaxError as e:
        return ("error", str(e))
    finally:
        parser._lark = saved
    return ("ok", spec, repr([(n.line, n.col) for n in _nodes(spec)]))


def _nodes(node):
    yield node
    for name in getattr(node, "__dataclass_fields__", {}):
        child = getattr(node, name)
        if hasattr(child, "__dataclass_fields__"):
            yield from _nodes(child)


@settings(max_examples=400, deadline=None)
@given(edited_texts())
def test_the_loaded_parser_parses_as_the_built_one(text):
    assert _outcome(text, parser._lark()) == _outcome(text, _BUILT)
