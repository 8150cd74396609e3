"""SPECTRL abstract syntax: frozen dataclasses. Positions never take part in equality.

Predicates: ``Atom``, ``Const`` (true/false), ``Not``, ``And``, ``Or``.
Specifications: ``Achieve``, ``Ensuring``, ``Seq``, ``Choice`` (paper, Section 2).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass, field

# An atom argument: an integer or float, a bare name, or a vector of numbers.
Arg = int | float | str | tuple[float, ...]


@dataclass(frozen=True)
class _Node:
    line: int | None = field(default=None, compare=False, repr=False, kw_only=True)
    col: int | None = field(default=None, compare=False, repr=False, kw_only=True)


# ---------------------------------------------------------------- predicates


@dataclass(frozen=True)
class Atom(_Node):
    """An atomic predicate ``name`` or ``name(arg, ...)``, interpreted by the environment."""

    name: str
    args: tuple[Arg, ...] = ()


@dataclass(frozen=True)
class Const(_Node):
    """``true`` or ``false``."""

    value: bool


@dataclass(frozen=True)
class Not(_Node):
    """``!b``; quantitative value: minus the operand's (beyond the paper)."""

    arg: Pred


@dataclass(frozen=True)
class And(_Node):
    """``b1 & b2``; quantitative value: the min."""

    left: Pred
    right: Pred


@dataclass(frozen=True)
class Or(_Node):
    """``b1 | b2``; quantitative value: the max."""

    left: Pred
    right: Pred


Pred = Atom | Const | Not | And | Or
PRED_TYPES = (Atom, Const, Not, And, Or)

# ---------------------------------------------------------------- specifications


@dataclass(frozen=True)
class Achieve(_Node):
    """``achieve b``: some state satisfies b."""

    pred: Pred


@dataclass(frozen=True)
class Ensuring(_Node):
    """``phi ensuring b``: phi holds and every state satisfies b."""

    spec: Spec
    pred: Pred


@dataclass(frozen=True)
class Seq(_Node):
    """``phi1 ; phi2``: phi1 on a prefix, then phi2 on the rest (from the next state)."""

    first: Spec
    second: Spec


@dataclass(frozen=True)
class Choice(_Node):
    """``phi1 or phi2``."""

    left: Spec
    right: Spec


Spec = Achieve | Ensuring | Seq | Choice
SPEC_TYPES = (Achieve, Ensuring, Seq, Choice)


def size(spec: Spec) -> int:
    """|phi|: the number of operators (achieve, ensuring, ;, or), as in the paper's bound."""
    if isinstance(spec, Achieve):
        return 1
    if isinstance(spec, Ensuring):
        return 1 + size(spec.spec)
    if isinstance(spec, Seq):
        return 1 + size(spec.first) + size(spec.second)
    if isinstance(spec, Choice):
        return 1 + size(spec.left) + size(spec.right)
    raise TypeError(f"not a specification: {spec!r}")


def iter_preds(node: Spec | Pred) -> Iterator[Pred]:
    """Every predicate occurring directly in a specification (targets and constraints)."""
    if isinstance(node, PRED_TYPES):
        yield node
    elif isinstance(node, Achieve):
        yield node.pred
    elif isinstance(node, Ensuring):
        yield from iter_preds(node.spec)
        yield node.pred
    elif isinstance(node, Seq):
        yield from iter_preds(node.first)
        yield from iter_preds(node.second)
    elif isinstance(node, Choice):
        yield from iter_preds(node.left)
        yield from iter_preds(node.right)


def atoms(node: Spec | Pred) -> list[Atom]:
    """The distinct atoms of a specification or predicate, in order of first occurrence."""
    seen: dict[Atom, None] = {}

    def walk(p: Pred) -> None:
        if isinstance(p, Atom):
            seen.setdefault(p, None)
        elif isinstance(p, Not):
            walk(p.arg)
        elif isinstance(p, And | Or):
            walk(p.left)
            walk(p.right)

    for p in iter_preds(node):
        walk(p)
    return list(seen)


def rebuild(node, leaf=None, pos=None):
    """A copy of an AST: atoms and constants mapped by ``leaf(node) -> Pred`` (keep the node
    by returning it), every node's position by ``pos(node) -> {"line": .., "col": ..}``."""
    if isinstance(node, Atom | Const):
        if leaf is not None:
            new = leaf(node)
            if new is not node:
                return new
        return dataclasses.replace(node, **pos(node)) if pos is not None else node
    children = {
        f.name: rebuild(getattr(node, f.name), leaf, pos)
        for f in dataclasses.fields(node)
        if isinstance(getattr(node, f.name), _Node)
    }
    if pos is not None:
        children.update(pos(node))
    return dataclasses.replace(node, **children)


def conj(a: Pred, b: Pred) -> Pred:
    """``a & b``, dropping a ``true`` operand (the result means the same)."""
    if isinstance(a, Const) and a.value:
        return b
    if isinstance(b, Const) and b.value:
        return a
    if a == b:
        return a
    return And(a, b)


TRUE = Const(True)
FALSE = Const(False)
