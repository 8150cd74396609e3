"""The target programs of a path: each atom's program from its bound predicate, joined by
the connectives (``&`` min, ``|`` max, ``!`` neg, ``true``/``false`` +-inf).

Nothing here knows a predicate by name: an atom's program is whatever its bound function
gives (:func:`dirl_cli.predicates.program.program_of`), for built-in and user predicates alike.
"""

from __future__ import annotations

import math
from typing import Any

from dirl_cli.core.errors import DirlError
from dirl_cli.predicates.program import Expr, const, maximum, minimum, program_of
from dirl_cli.spec.ast import And, Atom, Const, Not, Or, Pred
from dirl_cli.spec.printer import to_text


class UnsupportedAtom(DirlError):
    """An atom whose quantitative function has no primitive form."""

    def __init__(self, atom: Atom, kind: str):
        self.atom = atom
        text = to_text(atom)
        super().__init__(
            f"cannot compile `{text}` for export: the `{kind}` predicate `{atom.name}` has no "
            "primitive form (a bound predicate is a dirl_cli.predicates.program.Program or has "
            "a `primitive()` method; see docs/export.md). `dirl export --format onnx` exports "
            "the edge policies anyway and leaves the switching to you"
        )


def atom_program(atom: Atom, fn: Any, obs_dim: int, kind: str) -> Expr:
    """The checked program of one bound atom; raises :class:`UnsupportedAtom`."""
    program = program_of(fn, obs_dim, f"`{to_text(atom)}`")
    if program is None:
        raise UnsupportedAtom(atom, kind)
    return program


def pred_program(pred: Pred, fns: dict[Atom, Any], obs_dim: int, kind: str) -> Expr:
    """The program of a predicate, in :func:`~dirl_cli.predicates.bind.compile_pred`'s order."""
    if isinstance(pred, Atom):
        return atom_program(pred, fns[pred], obs_dim, kind)
    if isinstance(pred, Const):
        return const(math.inf if pred.value else -math.inf)
    if isinstance(pred, Not):
        return -pred_program(pred.arg, fns, obs_dim, kind)
    if isinstance(pred, And | Or):
        op = minimum if isinstance(pred, And) else maximum
        return op(
            pred_program(pred.left, fns, obs_dim, kind),
            pred_program(pred.right, fns, obs_dim, kind),
        )
    raise TypeError(f"not a predicate: {pred!r}")
