"""Derived coordinates: small arithmetic over the observation's named coordinates.

An env file may name quantities its observation holds only implicitly, and its atoms may
then use them like coordinates::

    observation:
      - {names: [c1, s1, c2, s2, w1, w2]}        # Acrobot: cos/sin of both joints
    derived:
      tip: -c1 - (c1*c2 - s1*s2)                  # the tip's height, -cos(t1) - cos(t1 + t2)
    atoms:
      tip_above: {params: [h], halfspace: {dims: [tip], normal: [1], offset: h}}

The grammar is tiny and parsed by lark (never ``eval``): numbers, coordinate names (and
names of earlier derived coordinates), ``+ - *``, ``/`` by a number, ``^`` a whole power
from 1 to 8, parentheses, and the functions ``abs``, ``sqrt``, ``min`` and ``max`` (min
and max of two or more). Each derived coordinate becomes one
:class:`~dirl_cli.predicates.program.Expr`, so an atom over it is still a
:class:`~dirl_cli.predicates.program.Program`: training, TorchScript and ONNX export read
the same expression. Imports numpy and lark only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache
from typing import Any

from lark import Lark, Token, Tree
from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken

from dirl_cli.core.errors import KeyProblem, did_you_mean
from dirl_cli.predicates.program import Expr, const, fold, lift, maximum, minimum, obs, sqrt

__all__ = ["MAX_CHARS", "DerivedProblem", "compile_derived", "parse_expression"]

MAX_CHARS = 2000
"""The longest expression text (the parse tree is then small enough to walk recursively)."""
MAX_DERIVED = 100
MAX_POWER = 8
FUNCTIONS = {"abs": 1, "sqrt": 1, "min": 2, "max": 2}
"""The functions an expression may call, with their least number of arguments."""

_GRAMMAR = r"""
?start: sum
?sum: product
    | sum "+" product      -> add
    | sum "-" product      -> sub
?product: unary
    | product "*" unary    -> mul
    | product "/" unary    -> div
?unary: power
    | "-" unary            -> neg
    | "+" unary
?power: atom
    | atom "^" INT         -> pow
?atom: NUMBER              -> number
    | NAME                 -> name
    | NAME "(" sum ("," sum)* ")" -> call
    | "(" sum ")"
NAME: /[A-Za-z_][A-Za-z0-9_]*/
NUMBER: /(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?/
INT: /\d+/
%ignore /[ \t]+/
"""


class DerivedProblem(KeyProblem):
    """A problem with a derived coordinate: at ``keys`` of the env file, ``column``
    characters into its expression (0: the expression as a whole)."""

    section = ("derived",)

    def __init__(self, message: str, *keys: Any, column: int = 0):
        super().__init__(message, *keys)
        self.column = column


@lru_cache(maxsize=1)
def _parser() -> Lark:
    return Lark(_GRAMMAR, parser="lalr", propagate_positions=True)


def _col(node: Tree | Token) -> int:
    if isinstance(node, Token):
        return (node.column or 1) - 1
    return (getattr(node.meta, "column", 1) or 1) - 1


def parse_expression(
    text: Any, names: Sequence[str], earlier: dict[str, Expr] | None = None, key: str = ""
) -> Expr:
    """``text`` as an :class:`Expr` over the coordinates ``names`` (by position) and the
    derived coordinates ``earlier``; :class:`DerivedProblem` located at ``key``."""
    earlier = earlier or {}
    if isinstance(text, bool) or not isinstance(text, str | int | float):
        raise DerivedProblem(
            "a derived coordinate is an expression over the coordinates' names, e.g. "
            "`-c1 - (c1*c2 - s1*s2)`",
            key,
        )
    text = str(text)
    if len(text) > MAX_CHARS:
        raise DerivedProblem(f"an expression is at most {MAX_CHARS} characters", key)
    if not text.strip():
        raise DerivedProblem("the expression is empty", key)
    return _Reader(names, earlier, key).walk(_parse(text, key))


def _parse(text: str, key: str) -> Tree:
    """lark's tree of ``text``; its syntax errors as :class:`DerivedProblem` at ``key``."""
    try:
        return _parser().parse(text)
    except UnexpectedCharacters as e:
        raise DerivedProblem(
            f"unexpected `{text[e.pos_in_stream]}` at column {e.column} of the expression "
            "(it takes numbers, names, + - * / ^, parentheses, abs, sqrt, min, max)",
            key,
            column=e.column - 1,
        ) from None
    except UnexpectedEOF:
        raise DerivedProblem(
            "the expression ends too early (an operand or `)` is missing)", key, column=len(text)
        ) from None
    except UnexpectedToken as e:
        if e.token.type == "$END":
            raise DerivedProblem(
                "the expression ends too early (an operand or `)` is missing)",
                key,
                column=len(text),
            ) from None
        raise DerivedProblem(
            f"unexpected `{e.token}` at column {e.column} of the expression",
            key,
            column=(e.column or 1) - 1,
        ) from None
    except UnexpectedInput as e:  # any other syntax error lark reports
        raise DerivedProblem(f"cannot parse the expression: {e}", key) from None


_PASS_THROUGH = ("unary", "start", "sum", "product", "power", "atom")
"""Rules whose node stands for its first child."""


class _Reader:
    """A parse tree to an :class:`Expr`: one method per grammar rule (:data:`_RULES`), each
    raising :class:`DerivedProblem` located at ``key`` and the offending column."""

    def __init__(self, names: Sequence[str], earlier: dict[str, Expr], key: str):
        self.names = names
        self.earlier = earlier
        self.key = key
        self.known = [*names, *earlier]

    def problem(self, message: str, at: Tree | Token) -> DerivedProblem:
        return DerivedProblem(message, self.key, column=_col(at))

    def walk(self, node: Tree | Token) -> Expr:
        if isinstance(node, Token):
            raise self.problem(f"unexpected `{node}`", node)
        rule = _RULES.get(node.data, _Reader.other)
        return rule(self, node, node.children)

    def number(self, node: Tree, kids: list) -> Expr:
        v = float(kids[0])
        if not math.isfinite(v):
            raise self.problem(f"`{kids[0]}` is not a finite number", kids[0])
        return const(v)

    def name(self, node: Tree, kids: list) -> Expr:
        n = str(kids[0])
        if n in self.earlier:
            return self.earlier[n]
        if n in self.names:
            return obs(list(self.names).index(n))
        hint = did_you_mean(n, self.known)
        if n in FUNCTIONS:
            hint = f" (`{n}` is a function: write `{n}(...)`)"
        elif not self.names:
            hint = " (name the coordinates with `names:` under `observation:`)"
        raise self.problem(
            f"`{n}` names no observation coordinate nor an earlier derived one{hint}", kids[0]
        )

    def call(self, node: Tree, kids: list) -> Expr:
        fname, args = str(kids[0]), [self.walk(k) for k in kids[1:]]
        if fname not in FUNCTIONS:
            raise self.problem(
                f"unknown function `{fname}` (the functions: {', '.join(FUNCTIONS)})", kids[0]
            )
        least = FUNCTIONS[fname]
        if (least == 1 and len(args) != 1) or len(args) < least:
            want = "one argument" if least == 1 else "two or more arguments"
            raise self.problem(f"`{fname}` takes {want}, got {len(args)}", kids[0])
        if fname == "abs":
            return abs(args[0])
        if fname == "sqrt":
            return sqrt(args[0])
        return fold(minimum if fname == "min" else maximum, args)

    def neg(self, node: Tree, kids: list) -> Expr:
        return -self.walk(kids[0])

    def pow(self, node: Tree, kids: list) -> Expr:
        base, p = self.walk(kids[0]), int(kids[1])
        if not 1 <= p <= MAX_POWER:
            raise self.problem(f"a power is a whole number from 1 to {MAX_POWER}, got {p}", kids[1])
        return fold(Expr.__mul__, [base] * p)

    def add(self, node: Tree, kids: list) -> Expr:
        return self.walk(kids[0]) + self.walk(kids[1])

    def sub(self, node: Tree, kids: list) -> Expr:
        return self.walk(kids[0]) - self.walk(kids[1])

    def mul(self, node: Tree, kids: list) -> Expr:
        return self.walk(kids[0]) * self.walk(kids[1])

    def div(self, node: Tree, kids: list) -> Expr:
        a, b = self.walk(kids[0]), self.walk(kids[1])
        if b.op != "const" and not (b.op == "neg" and b.args[0].op == "const"):
            raise self.problem(
                "divide only by a number (a predicate program has no division by a coordinate)",
                kids[1],
            )
        d = b.value if b.op == "const" else -b.args[0].value
        if d == 0:
            raise self.problem("division by zero", kids[1])
        return a * lift(1.0 / d)

    def other(self, node: Tree, kids: list) -> Expr:
        """A rule none of the others reads: its operands are read first (their problems
        come first), then a pass-through rule is its first child."""
        self.walk(kids[0]), self.walk(kids[1])  # as the binary rules read them
        if node.data in _PASS_THROUGH:
            return self.walk(kids[0])
        raise self.problem(f"cannot read `{node.data}`", node)


_RULES: dict[str, Any] = {
    "number": _Reader.number,
    "name": _Reader.name,
    "call": _Reader.call,
    "neg": _Reader.neg,
    "pow": _Reader.pow,
    "add": _Reader.add,
    "sub": _Reader.sub,
    "mul": _Reader.mul,
    "div": _Reader.div,
}
"""The grammar's rules (its aliases) to the :class:`_Reader` method reading each."""


def compile_derived(value: Any, names: Sequence[str]) -> dict[str, Expr]:
    """``derived:`` of an env file as name -> :class:`Expr`, in order (each may use the ones
    before it); :class:`DerivedProblem` at the offending entry."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise DerivedProblem("`derived` must map names to expressions, e.g. `tip: -c1 - c2`")
    if len(value) > MAX_DERIVED:
        raise DerivedProblem(f"at most {MAX_DERIVED} derived coordinates")
    out: dict[str, Expr] = {}
    for name, text in value.items():
        if not isinstance(name, str) or not name.isidentifier():
            raise DerivedProblem(f"`{name}` is not a coordinate name (letters, digits, `_`)", name)
        if name in names:
            raise DerivedProblem(
                f"`{name}` is already an observation coordinate; give the derived one its own name",
                name,
            )
        if name in FUNCTIONS:
            raise DerivedProblem(
                f"`{name}` is a function's name; give the coordinate another", name
            )
        out[name] = parse_expression(text, names, out, name)
    return out


def located_error(loc: Any, message: str, keys: Sequence[Any], column: int = 0) -> Any:
    """``loc.error`` at ``keys``, moved ``column`` characters into the expression when it is
    written on one line there (plain or quoted)."""
    err = loc.error(message, *keys)
    line, col = getattr(err, "line", None), getattr(err, "col", None)
    text = getattr(loc, "text", None)
    if column and line and col and isinstance(text, str):
        lines = text.splitlines()
        if 0 < line <= len(lines):
            src = lines[line - 1]
            start = col - 1 + (1 if src[col - 1 : col] in ("'", '"') else 0)
            if start + column <= len(src):
                return type(err)(
                    message, path=loc.path, line=line, col=start + column + 1, source=text
                )
    return err
