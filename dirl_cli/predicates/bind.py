"""Resolve the atoms of a specification against an environment's predicate registry.

:func:`check_spec` reports unknown names, wrong arity and wrong argument kinds as
:class:`~dirl_cli.core.errors.SpecError` at the atom's place; :func:`compile_pred` turns a
predicate into one vectorised quantitative function (min for ``&``, max for ``|``, minus
for ``!``; ``true``/``false`` are +-inf).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from dirl_cli.core.errors import SpecError, did_you_mean
from dirl_cli.predicates import (
    INT,
    NAME,
    NAME_OR_VECTOR,
    NUMBER,
    VECTOR,
    AtomDecl,
    PredicateRegistry,
    QuantFn,
)
from dirl_cli.spec.ast import And, Atom, Const, Not, Or, Pred, Spec, atoms


def _kind_ok(kind: str, arg: Any) -> bool:
    if kind == INT:
        return isinstance(arg, int) and not isinstance(arg, bool)
    if kind == NUMBER:
        return isinstance(arg, int | float) and not isinstance(arg, bool)
    if kind == NAME:
        return isinstance(arg, str)
    if kind == VECTOR:
        return isinstance(arg, tuple)
    if kind == NAME_OR_VECTOR:
        return isinstance(arg, str | tuple)
    return True


_KIND_WORDS = {
    INT: "an integer",
    NUMBER: "a number",
    NAME: "a name",
    VECTOR: "a vector [x, y, ...]",
    NAME_OR_VECTOR: "a name or a vector [x, y, ...]",
}


def check_atom(atom: Atom, registry: PredicateRegistry, env: Any) -> str | None:
    """Why ``atom`` is wrong for this environment, or None."""
    decl = registry.get(atom.name)
    if decl is None:
        names = registry.names()
        return (
            f"unknown predicate `{atom.name}` for a `{registry.kind}` environment"
            f"{did_you_mean(atom.name, names)}"
        )
    if len(atom.args) != len(decl.params):
        n = len(decl.params)
        return (
            f"`{atom.name}` takes {n} argument{'s' if n != 1 else ''} ({decl.signature()}),"
            f" got {len(atom.args)}"
        )
    for (pname, kind), arg in zip(decl.params, atom.args, strict=True):
        if not _kind_ok(kind, arg):
            return f"argument `{pname}` of `{atom.name}` must be {_KIND_WORDS.get(kind, kind)}, got `{arg}`"
    if decl.validate is not None:
        return decl.validate(atom.args, env)
    return None


def check_spec(
    spec: Spec | Pred,
    registry: PredicateRegistry,
    env: Any,
    *,
    path: str | Path | None = None,
    source: str | None = None,
) -> list[SpecError]:
    """Every problem with the atoms of ``spec`` (empty when it binds)."""
    problems = []
    for atom in atoms(spec):
        why = check_atom(atom, registry, env)
        if why is not None:
            problems.append(SpecError(why, path=path, line=atom.line, col=atom.col, source=source))
    return problems


def bind_atoms(spec: Spec | Pred, registry: PredicateRegistry, env: Any) -> dict[Atom, QuantFn]:
    """Quantitative functions of every atom (call :func:`check_spec` first)."""
    out: dict[Atom, QuantFn] = {}
    for atom in atoms(spec):
        decl: AtomDecl | None = registry.get(atom.name)
        assert decl is not None, atom
        out[atom] = decl.bind(atom.args, env)
    return out


class ConstValue:
    """The quantitative function of ``true`` (``value`` +inf) or ``false`` (-inf): the same
    value for every observation, which a caller may read instead of calling it."""

    def __init__(self, value: float):
        self.value = float(value)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.full(len(obs), self.value)


def compile_pred(pred: Pred, fns: dict[Atom, QuantFn]) -> QuantFn:
    """One vectorised quantitative function for a predicate."""
    if isinstance(pred, Atom):
        return fns[pred]
    if isinstance(pred, Const):
        return ConstValue(np.inf if pred.value else -np.inf)
    if isinstance(pred, Not):
        f = compile_pred(pred.arg, fns)
        return lambda obs: -f(obs)
    if isinstance(pred, And | Or):
        f, g = compile_pred(pred.left, fns), compile_pred(pred.right, fns)
        op: Callable = np.minimum if isinstance(pred, And) else np.maximum
        return lambda obs: op(f(obs), g(obs))
    raise TypeError(f"not a predicate: {pred!r}")
