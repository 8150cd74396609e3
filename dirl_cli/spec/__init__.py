"""The SPECTRL language: grammar, AST, parser, printer and semantics (no torch, no gymnasium)."""

from dirl_cli.spec.ast import (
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
from dirl_cli.spec.parser import parse_predicate, parse_spec
from dirl_cli.spec.printer import to_text

__all__ = [
    "Achieve",
    "And",
    "Atom",
    "Choice",
    "Const",
    "Ensuring",
    "Not",
    "Or",
    "Pred",
    "Seq",
    "Spec",
    "parse_predicate",
    "parse_spec",
    "to_text",
]
