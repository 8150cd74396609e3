"""The error types of dirl. Every error a user can cause is a :class:`DirlError`.

The CLI turns a ``DirlError`` into its one-line (or caret-annotated) message and exit
code 1; anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from pathlib import Path


class DirlError(Exception):
    """Root of every error caused by user input (files, flags, checkpoints)."""

    def __init__(self, message: str):
        super().__init__(message)
        self.message = message

    def __str__(self) -> str:
        return self.message


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """Return ``" (did you mean `x`?)"`` for the closest choice, or a list of valid ones."""
    choices = sorted(set(choices))
    close = difflib.get_close_matches(word, choices, n=1, cutoff=0.5)
    if close:
        return f"; did you mean `{close[0]}`?"
    if choices and len(choices) <= 12:
        return "; expected one of: " + ", ".join(f"`{c}`" for c in choices)
    return ""


def caret_block(text: str, line: int, col: int) -> str:
    """The offending line of ``text`` (1-based ``line``/``col``) with a caret under ``col``."""
    lines = text.splitlines() or [""]
    line = max(1, min(line, len(lines)))
    src = lines[line - 1].replace("\t", " ")
    return f"    {src}\n    {' ' * max(col - 1, 0)}^"


class LocatedError(DirlError):
    """An error at a place in a file: ``file:line:col: message``, the line and a caret."""

    def __init__(
        self,
        message: str,
        *,
        path: str | Path | None = None,
        line: int | None = None,
        col: int | None = None,
        source: str | None = None,
    ):
        self.path = str(path) if path is not None else "<spec>"
        self.line = line
        self.col = col
        self.source = source
        self.reason = message
        where = self.path
        if line is not None:
            where += f":{line}"
            if col is not None:
                where += f":{col}"
        full = f"{where}: {message}"
        if source is not None and line is not None:
            full += "\n" + caret_block(source, line, col or 1)
        super().__init__(full)


class SpecSyntaxError(LocatedError):
    """A SPECTRL text that does not parse."""


class SpecError(LocatedError):
    """A SPECTRL text that parses but is wrong for its environment (unknown predicate, arity)."""


class ConfigError(LocatedError):
    """A task or environment file (YAML) that is malformed or has wrong values."""


class CheckpointError(DirlError):
    """A run directory that is missing, truncated, corrupted or from an incompatible version."""


class TrainingError(DirlError):
    """Training finished without a path to a final vertex (all candidate edges failed)."""


class UntrustedCodeError(DirlError):
    """A file from a run directory would import and run Python code; needs ``--trust-code``."""


class UsageError(DirlError):
    """Bad or conflicting command-line options (exit code 2, click's convention)."""
