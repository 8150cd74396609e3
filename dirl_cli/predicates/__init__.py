"""Atomic predicates, registered by name per environment kind.

An atomic predicate is *declared* with its parameter kinds (so ``dirl check`` can check
arity and argument types without building a simulator) and *bound* with concrete
arguments and the environment definition into a vectorised function
``f(obs: (n, obs_dim) float array) -> (n,) float array``: its quantitative value,
positive exactly when the predicate holds (paper, appendix "Shaped Rewards"). The
built-in predicates bind to a :class:`~dirl_cli.predicates.program.Program`, the value
written once as an expression over the observation that training (numpy) and export
(torch, ONNX) both run; a user's bound function may be one too, or any callable (with a
``primitive()`` method when it should be exportable).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

QuantFn = Callable[[np.ndarray], np.ndarray]

# Parameter kinds an atom can declare.
INT = "int"  # an integer number
NUMBER = "number"  # any number
NAME = "name"  # a bare identifier
VECTOR = "vector"  # [x, y, ...]
NAME_OR_VECTOR = "name|vector"


@dataclass(frozen=True)
class AtomDecl:
    """A registered atomic predicate: its name, parameters and how to bind it."""

    name: str
    params: tuple[tuple[str, str], ...]  # (parameter name, kind)
    doc: str
    bind: Callable[[tuple[Any, ...], Any], QuantFn]  # (args, env definition) -> QuantFn
    # Optional extra validation of the arguments against the env definition; returns an
    # error message (without location) or None.
    validate: Callable[[tuple[Any, ...], Any], str | None] | None = None

    def signature(self) -> str:
        inner = ", ".join(f"{n}: {k}" for n, k in self.params)
        return f"{self.name}({inner})" if self.params else self.name


class PredicateRegistry:
    """The atomic predicates of one environment kind, by name."""

    def __init__(self, kind: str):
        self.kind = kind
        self._decls: dict[str, AtomDecl] = {}

    def register(
        self,
        name: str,
        params: Sequence[tuple[str, str]] = (),
        doc: str = "",
        validate: Callable[[tuple[Any, ...], Any], str | None] | None = None,
    ) -> Callable[[Callable[[tuple[Any, ...], Any], QuantFn]], Callable[..., QuantFn]]:
        """Decorator: ``@registry.register("reach", [("row", INT), ("col", INT)])``."""

        def deco(bind: Callable[[tuple[Any, ...], Any], QuantFn]):
            self._decls[name] = AtomDecl(name, tuple(params), doc, bind, validate)
            return bind

        return deco

    def add(self, decl: AtomDecl) -> None:
        self._decls[decl.name] = decl

    def get(self, name: str) -> AtomDecl | None:
        return self._decls.get(name)

    def names(self) -> list[str]:
        return sorted(self._decls)

    def decls(self) -> list[AtomDecl]:
        return [self._decls[n] for n in self.names()]
