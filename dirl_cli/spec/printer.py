"""The canonical printer: AST -> SPECTRL text that parses back to an equal AST.

Parentheses appear only where precedence or left-nesting requires them; ``achieve`` is
left implicit (a bare predicate means ``achieve b``), as in the paper.
"""

from __future__ import annotations

from dirl_cli.spec.ast import Achieve, And, Arg, Atom, Choice, Const, Ensuring, Not, Or, Seq

# precedence levels, loosest first
_OR, _SEQ, _ENS, _PDISJ, _PCONJ, _PNOT, _ATOM = range(7)


def _num(x: float | int) -> str:
    if isinstance(x, bool):  # pragma: no cover - bools are not args
        return str(int(x))
    if isinstance(x, int):
        return str(x)
    return repr(float(x))


def _arg(a: Arg) -> str:
    if isinstance(a, str):
        return a
    if isinstance(a, tuple):
        return "[" + ", ".join(_num(x) for x in a) + "]"
    return _num(a)


def _level(node) -> int:
    if isinstance(node, Choice):
        return _OR
    if isinstance(node, Seq):
        return _SEQ
    if isinstance(node, Ensuring):
        return _ENS
    if isinstance(node, Achieve):
        return _level(node.pred)
    if isinstance(node, Or):
        return _PDISJ
    if isinstance(node, And):
        return _PCONJ
    if isinstance(node, Not):
        return _PNOT
    return _ATOM


def _wrap(node, min_level: int) -> str:
    s = to_text(node)
    return f"({s})" if _level(node) < min_level else s


def to_text(node) -> str:
    """Canonical SPECTRL text of a specification or predicate."""
    if isinstance(node, Atom):
        return (
            node.name if not node.args else f"{node.name}({', '.join(_arg(a) for a in node.args)})"
        )
    if isinstance(node, Const):
        return "true" if node.value else "false"
    if isinstance(node, Not):
        return "!" + _wrap(node.arg, _PNOT)
    if isinstance(node, And):
        return f"{_wrap(node.left, _PCONJ)} & {_wrap(node.right, _PCONJ + 1)}"
    if isinstance(node, Or):
        return f"{_wrap(node.left, _PDISJ)} | {_wrap(node.right, _PDISJ + 1)}"
    if isinstance(node, Achieve):
        # a bare predicate at specification level means achieve
        return to_text(node.pred)
    if isinstance(node, Ensuring):
        return f"{_wrap(node.spec, _ENS)} ensuring {_wrap(node.pred, _PDISJ)}"
    if isinstance(node, Seq):
        return f"{_wrap(node.first, _SEQ)} ; {_wrap(node.second, _SEQ + 1)}"
    if isinstance(node, Choice):
        return f"{_wrap(node.left, _OR)} or {_wrap(node.right, _OR + 1)}"
    raise TypeError(f"cannot print {node!r}")
