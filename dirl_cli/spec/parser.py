"""SPECTRL text -> AST, with errors that point at the place and say what was expected.

The grammar (``grammar.lark``, packaged) is compiled once with LALR. Syntax errors become
:class:`~dirl_cli.core.errors.SpecSyntaxError` carrying ``file:line:col``, the offending line and
a caret; a wrong sort of operand (``(a ; b) | c``) is reported the same way.

Every entry point (task files, bare ``.spectrl`` files, predicate aliases) goes through
here, so the limits of :mod:`dirl_cli.core.limits` are applied here: text longer than
``SPEC_MAX_CHARS`` or with more than ``SPEC_MAX_TOKENS`` tokens is refused before lark sees
it, lark's ``Transformer_NonRecursive`` turns the parse tree into the AST, and an AST of more
than ``SPEC_MAX_NODES`` nodes or deeper than ``SPEC_MAX_DEPTH`` is refused at the node that
crosses the bound (hand-written below: lark has no node or depth limit, and the error must be
located at that node).
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Callable
from functools import lru_cache
from importlib import resources
from pathlib import Path

import lark
from lark import Lark, Token, Transformer_NonRecursive, Tree, v_args
from lark.exceptions import (
    LarkError,
    UnexpectedCharacters,
    UnexpectedEOF,
    UnexpectedInput,
    UnexpectedToken,
    VisitError,
)
from lark.grammar import Rule
from lark.lexer import TerminalDef

from dirl_cli.core.errors import SpecSyntaxError
from dirl_cli.core.limits import SPEC_MAX_CHARS, SPEC_MAX_DEPTH, SPEC_MAX_NODES, SPEC_MAX_TOKENS
from dirl_cli.spec.ast import (
    PRED_TYPES,
    SPEC_TYPES,
    Achieve,
    And,
    Atom,
    Choice,
    Const,
    Ensuring,
    Not,
    Or,
    Pred,
    Seq,
    Spec,
)

# Maps a position in the spec text to (path, line, col, source text) in the file holding it.
Origin = Callable[[int, int], tuple[str, int, int, str]]

_WORDS = {
    "OR": "`or`",
    "SEMI": "`;`",
    "ENSURING": "`ensuring`",
    "ACHIEVE": "`achieve`",
    "BAR": "`|`",
    "AMP": "`&`",
    "BANG": "`!`",
    "TRUE": "`true`",
    "FALSE": "`false`",
    "LPAR": "`(`",
    "RPAR": "`)`",
    "LSQB": "`[`",
    "RSQB": "`]`",
    "COMMA": "`,`",
    "NAME": "a predicate name",
    "NUMBER": "a number",
    "$END": "the end of the text",
}
_STARTERS = {"NAME", "TRUE", "FALSE", "LPAR", "BANG"}
_SPEC_OPS = ["OR", "SEMI", "ENSURING"]
_PRED_OPS = ["BAR", "AMP"]


_OPTIONS = {"parser": "lalr", "propagate_positions": True, "maybe_placeholders": True}
TABLE_FILE = "grammar_table.json"
"""The parser built from ``grammar.lark``, as lark serializes it (plain JSON, shipped beside
the grammar): loading it takes about 1 ms where building the LALR tables takes about 19
(docs/benchmarks.md, "Rooms: CPU per env step, second pass"). Used only when it was
written from this very grammar by this very lark version; otherwise the grammar is built as
before.
Rewrite it with :func:`write_grammar_table` after changing the grammar or lark."""


def _grammar() -> str:
    return resources.files("dirl_cli.spec").joinpath("grammar.lark").read_text(encoding="utf-8")


def _build(grammar: str) -> Lark:
    return Lark(grammar, **_OPTIONS)


@lru_cache(maxsize=1)
def _lark() -> Lark:
    grammar = _grammar()
    try:
        text = resources.files("dirl_cli.spec").joinpath(TABLE_FILE).read_text(encoding="utf-8")
        table = json.loads(text)
    except (OSError, ValueError):  # not shipped, or not JSON: build it
        return _build(grammar)
    if not isinstance(table, dict) or table.get("key") != _table_key(grammar):
        return _build(grammar)  # another grammar or lark version wrote it
    try:
        return Lark._load_from_dict(*_decode(table["data"], table["memo"]))
    except Exception:  # a damaged table (any error lark's loader raises on it): build it
        return _build(grammar)


def _table_key(grammar: str) -> dict:
    """What a table must have been written from: this grammar, these options, this lark."""
    digest = hashlib.sha256(grammar.encode("utf-8")).hexdigest()
    return {"grammar_sha256": digest, "options": _OPTIONS, "lark": lark.__version__}


def grammar_table() -> str:
    """The JSON text of :data:`TABLE_FILE` for the grammar and lark of this install."""
    grammar = _grammar()
    data, memo = _build(grammar).memo_serialize([TerminalDef, Rule])
    table = {"key": _table_key(grammar), "data": data, "memo": memo}
    return json.dumps(table, indent=None, sort_keys=True) + "\n"


def write_grammar_table() -> Path:
    """Write :data:`TABLE_FILE` beside ``grammar.lark`` in this source tree."""
    path = Path(__file__).with_name(TABLE_FILE)
    path.write_text(grammar_table(), encoding="utf-8")
    return path


def _decode(data: dict, memo: dict) -> tuple[dict, dict]:
    """lark's serialized parser from its JSON form: JSON turned the integer keys of the memo,
    the token list and the parse table into strings, and the tuples of the table's actions
    and of the rules' ``empty_indices`` into lists; everything else is as lark wrote it."""
    memo = {int(k): v for k, v in memo.items()}
    for v in memo.values():
        opts = v.get("options")
        if isinstance(opts, dict) and isinstance(opts.get("empty_indices"), list):
            opts["empty_indices"] = tuple(opts["empty_indices"])
    table = data["parser"]["parser"]
    table["tokens"] = {int(k): v for k, v in table["tokens"].items()}
    table["states"] = {
        int(state): {int(tok): tuple(action) for tok, action in actions.items()}
        for state, actions in table["states"].items()
    }
    return data, memo


def describe_expected(expected: set[str]) -> str:
    """Lark terminal names -> words a user understands."""
    expected = set(expected)
    parts: list[str] = []
    if "NUMBER" in expected:
        parts.append("an argument (a number, a name or `[x, y]`)")
        expected -= {"NUMBER", "LSQB", "NAME"}
    if expected & (_STARTERS - {"LPAR"}):
        if "ACHIEVE" in expected:
            parts.append("a specification (`achieve b`, a predicate or `(`)")
        else:
            parts.append("a predicate (a name, `true`, `false`, `!` or `(`)")
        expected -= _STARTERS | {"ACHIEVE"}
    ops = [t for t in _SPEC_OPS + _PRED_OPS if t in expected]
    if ops:
        parts.append("an operator (" + ", ".join(_WORDS[t] for t in ops) + ")")
        expected -= set(ops)
    for t in sorted(expected, key=lambda t: (t == "$END", t)):
        parts.append(_WORDS.get(t, t.lower()))
    if not parts:
        return "something else"
    return parts[0] if len(parts) == 1 else ", ".join(parts[:-1]) + " or " + parts[-1]


def _token_words(tok: Token) -> str:
    if tok.type == "$END":
        return "the end of the text"
    if tok.type == "NAME":
        return f"name `{tok.value}`"
    if tok.type == "NUMBER":
        return f"number `{tok.value}`"
    return f"`{tok.value}`"


class _SortError(Exception):
    def __init__(self, message: str, line: int | None, col: int | None):
        super().__init__(message)
        self.message, self.line, self.col = message, line, col


def _pos(tree_or_tok) -> tuple[int | None, int | None]:
    if isinstance(tree_or_tok, Token):
        return tree_or_tok.line, tree_or_tok.column
    meta = getattr(tree_or_tok, "meta", None)
    if meta is not None and not getattr(meta, "empty", True):
        return meta.line, meta.column
    return None, None


def _as_pred(node, what: str, line, col) -> Pred:
    if isinstance(node, PRED_TYPES):
        return node
    sort = "a specification"
    raise _SortError(
        f"{what} needs a predicate, but got {sort}; predicates are joined by `&` and `|`,"
        " specifications by `;` and `or`",
        node.line if node.line is not None else line,
        node.col if node.col is not None else col,
    )


def _as_spec(node) -> Spec:
    if isinstance(node, SPEC_TYPES):
        return node
    return Achieve(node, line=node.line, col=node.col)  # a bare predicate means achieve b


@v_args(meta=True)
class _ToAst(Transformer_NonRecursive):
    """One method per grammar rule: (meta, children already converted) -> AST node; lark's
    non-recursive transformer walks the tree, so the user's nesting costs no Python stack."""

    def __init__(self):
        super().__init__(visit_tokens=False)

    def ptrue(self, meta, _):
        return Const(True, line=meta.line, col=meta.column)

    def pfalse(self, meta, _):
        return Const(False, line=meta.line, col=meta.column)

    def bare_atom(self, meta, children):
        return Atom(str(children[0]), (), line=meta.line, col=meta.column)

    def call_atom(self, meta, children):
        name, _lpar, args, _rpar = children
        return Atom(str(name), tuple(args or ()), line=meta.line, col=meta.column)

    def args(self, meta, children):
        return [c for c in children if not (isinstance(c, Token) and c.type == "COMMA")]

    def num(self, meta, children):
        return _number(children[0])

    def name_arg(self, meta, children):
        return str(children[0])

    def vector(self, meta, children):
        return tuple(
            float(_number(c)) for c in children if isinstance(c, Token) and c.type == "NUMBER"
        )

    def paren(self, meta, children):
        return children[1]

    def pnot(self, meta, children):
        op, arg = children
        return Not(_as_pred(arg, "`!`", *_pos(op)), line=meta.line, col=meta.column)

    def pand(self, meta, children):
        return _binary(And, "`&`", meta, children)

    def por(self, meta, children):
        return _binary(Or, "`|`", meta, children)

    def achieve(self, meta, children):
        op, pred = children
        return Achieve(_as_pred(pred, "`achieve`", *_pos(op)), line=meta.line, col=meta.column)

    def ensuring(self, meta, children):
        spec, op, pred = children
        return Ensuring(
            _as_spec(spec),
            _as_pred(pred, "the right side of `ensuring`", *_pos(op)),
            line=meta.line,
            col=meta.column,
        )

    def sequence(self, meta, children):
        first, _op, second = children
        return Seq(_as_spec(first), _as_spec(second), line=meta.line, col=meta.column)

    def choice(self, meta, children):
        left, _op, right = children
        return Choice(_as_spec(left), _as_spec(right), line=meta.line, col=meta.column)


def _binary(cls, what: str, meta, children):
    left, op, right = children
    pos = _pos(op)
    return cls(
        _as_pred(left, what, *pos), _as_pred(right, what, *pos), line=meta.line, col=meta.column
    )


def _number(tok: Token) -> int | float:
    text = str(tok)
    try:
        return int(text)
    except ValueError:
        return float(text)


def _to_ast(tree: Tree):
    """The AST of a lark tree; a wrong sort of operand comes out as :class:`_SortError`."""
    try:
        return _ToAst().transform(tree)
    except VisitError as err:  # lark wraps what a rule raises; the sort error is ours
        raise err.orig_exc from None


_CHILDREN = ("arg", "left", "right", "pred", "spec", "first", "second")  # AST fields


def _check_size(ast, text: str, path, origin) -> None:
    """Refuse an AST beyond the node and depth limits, at the node that crosses them (by
    hand: lark has neither limit, and the error names the node)."""
    nodes = 0
    todo = [(ast, 1)]
    while todo:
        n, d = todo.pop()
        nodes += 1
        if nodes > SPEC_MAX_NODES:
            _raise(
                f"the specification has more than {SPEC_MAX_NODES:,} operators and predicates"
                " (the limit); split the task",
                n.line or 1,
                n.col,
                text,
                path,
                origin,
            )
        if d > SPEC_MAX_DEPTH:
            _raise(
                f"the specification nests more than {SPEC_MAX_DEPTH} levels deep here (the"
                " limit; a chain `a; b; ...` or `a | b | ...` nests a level per operator):"
                " split the task",
                n.line or 1,
                n.col,
                text,
                path,
                origin,
            )
        todo.extend((c, d + 1) for f in _CHILDREN if (c := getattr(n, f, None)) is not None)


_TOKEN = re.compile(r"#[^\n]*|[A-Za-z0-9_.]+|\S")


def _token_beyond(text: str, limit: int) -> int | None:
    """Offset of the token after the first ``limit`` ones (comments skipped), else None (by
    hand: counted before lark runs, whose time grows with the tokens)."""
    count = 0
    for m in _TOKEN.finditer(text):
        if text[m.start()] != "#":
            count += 1
            if count > limit:
                return m.start()
    return None


def _position(text: str, offset: int) -> tuple[int, int]:
    line = text.count("\n", 0, offset) + 1
    return line, offset - (text.rfind("\n", 0, offset) + 1) + 1


def _raise(message: str, line: int | None, col: int | None, text: str, path, origin) -> None:
    if origin is not None and line is not None:
        fpath, fline, fcol, fsource = origin(line, col or 1)
        raise SpecSyntaxError(message, path=fpath, line=fline, col=fcol, source=fsource)
    raise SpecSyntaxError(message, path=path, line=line, col=col, source=text)


def _parse(text: str, path: str | Path | None, origin: Origin | None):
    if not isinstance(text, str):
        raise SpecSyntaxError(f"expected specification text, got {type(text).__name__}", path=path)
    if all(not ln.split("#", 1)[0].strip() for ln in text.splitlines()):
        _raise("the specification is empty; write e.g. `achieve goal`", 1, 1, text, path, origin)
    if len(text) > SPEC_MAX_CHARS:
        line, col = _position(text, SPEC_MAX_CHARS)
        _raise(
            f"the specification is longer than {SPEC_MAX_CHARS:,} characters (the limit);"
            " split the task",
            line,
            col,
            text,
            path,
            origin,
        )
    many = _token_beyond(text, SPEC_MAX_TOKENS)
    if many is not None:
        line, col = _position(text, many)
        _raise(
            f"the specification has more than {SPEC_MAX_TOKENS:,} names, numbers and symbols"
            " (the limit); split the task",
            line,
            col,
            text,
            path,
            origin,
        )
    try:
        ast = _to_ast(_lark().parse(text))
    except _SortError as err:
        _raise(err.message, err.line, err.col, text, path, origin)
    except UnexpectedToken as e:
        expected = describe_expected(_plausible(set(e.expected), text, e.pos_in_stream))
        if e.token.type == "$END":
            line, col = _end_position(text)
            msg = f"the specification ends too early: expected {expected}"
        else:
            line, col = e.line, e.column
            msg = f"unexpected {_token_words(e.token)}: expected {expected}"
            before = text[: e.pos_in_stream].rstrip()
            if e.token.type in ("AMP", "BAR") and before.endswith(e.token.value):
                msg += (
                    f" (`{e.token.value}{e.token.value}` is written as a single `{e.token.value}`)"
                )
        _raise(msg, line, col, text, path, origin)
    except UnexpectedCharacters as e:
        _raise(_bad_character(e, text), e.line, e.column, text, path, origin)
    except UnexpectedEOF as e:
        line, col = _end_position(text)
        _raise(
            f"the specification ends too early: expected {describe_expected(set(e.expected))}",
            line,
            col,
            text,
            path,
            origin,
        )
    except UnexpectedInput as e:  # pragma: no cover - other lark input errors
        _raise(
            f"cannot parse: {e}",
            getattr(e, "line", None),
            getattr(e, "column", None),
            text,
            path,
            origin,
        )
    except LarkError as e:  # pragma: no cover - defensive: never leak lark's types
        _raise(f"cannot parse: {e}", None, None, text, path, origin)
    _check_size(ast, text, path, origin)
    return ast


def _bad_character(e: UnexpectedCharacters, text: str) -> str:
    ch = text[e.pos_in_stream] if 0 <= e.pos_in_stream < len(text) else "?"
    hint = ""
    if ch in "&|" and text[e.pos_in_stream : e.pos_in_stream + 2] in ("&&", "||"):
        hint = f" (write a single `{ch}`)"
    elif ch in ("~", "¬"):
        hint = " (negation is `!`)"
    msg = f"unexpected character `{ch}`{hint}"
    allowed = getattr(e, "allowed", None)
    if allowed:
        msg += f": expected {describe_expected(_plausible(set(allowed), text, e.pos_in_stream))}"
    return msg


def _plausible(expected: set[str], text: str, pos: int | None) -> set[str]:
    """Drop `)` from LALR's lookahead set when no parenthesis is open at ``pos``."""
    if pos is None:
        return expected
    depth = 0
    for line in text[:pos].splitlines() or [""]:
        code = line.split("#", 1)[0]
        depth += code.count("(") - code.count(")")
    if depth <= 0:
        expected = expected - {"RPAR"}
    return expected or {"$END"}


def _end_position(text: str) -> tuple[int, int]:
    """Line and column just after the last non-blank, non-comment character."""
    lines = text.splitlines() or [""]
    for i in range(len(lines) - 1, -1, -1):
        code = lines[i].split("#", 1)[0].rstrip()
        if code:
            return i + 1, len(code) + 1
    return 1, 1


def parse_spec(text: str, *, path: str | Path | None = None, origin: Origin | None = None) -> Spec:
    """Parse a SPECTRL specification. A bare predicate means ``achieve`` it."""
    return _as_spec(_parse(text, path, origin))


def parse_predicate(
    text: str, *, path: str | Path | None = None, origin: Origin | None = None
) -> Pred:
    """Parse a predicate (no temporal operators)."""
    node = _parse(text, path, origin)
    if not isinstance(node, PRED_TYPES):
        line, col = node.line or 1, node.col or 1
        _raise(
            "expected a predicate, but this is a specification (it uses `achieve`, `ensuring`,"
            " `;` or `or`)",
            line,
            col,
            text,
            path,
            origin,
        )
    return node


__all__ = ["Origin", "Tree", "describe_expected", "parse_predicate", "parse_spec"]
