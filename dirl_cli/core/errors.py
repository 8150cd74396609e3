"""The error types of dirl. Every error a user can cause is a :class:`DirlError`.

The CLI turns a ``DirlError`` into its one-line (or caret-annotated) message and exit
code 1; anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Iterable
from pathlib import Path

# control characters (an ESC starts a terminal escape sequence), bidirectional overrides and
# lone surrogates (unprintable): never written to a terminal as they are
_UNSAFE = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069\ud800-\udfff]")


def _escape(m: re.Match) -> str:
    c = ord(m.group())
    return f"\\x{c:02x}" if c < 0x100 else f"\\u{c:04x}"


def sanitize(text: str) -> str:
    """``text`` with every character that could drive or garble a terminal written as an
    escape (``\\x1b``); newlines are kept, tabs become spaces. Idempotent."""
    return _UNSAFE.sub(_escape, text.replace("\t", " "))


def escape_controls(text: str) -> str:
    """:func:`sanitize` without touching tabs: for whole documents dirl prints (a graph's
    DOT or JSON text), whose layout must stay as written."""
    return _UNSAFE.sub(_escape, text)


def one_line(text: object, limit: int | None = None) -> str:
    """``text`` (a name, a field read from a run, a store or a task) made safe to print as
    part of one line: :func:`sanitize`, and line breaks written as ``\\n`` too, so it cannot
    fake another line of output; cut to ``limit`` characters when given."""
    out = sanitize(str(text)).replace("\n", "\\n")
    return out if limit is None or len(out) <= limit else out[: limit - 3] + "..."


class KeyProblem(Exception):
    """A problem at ``keys`` of an env file, under the class's ``section`` (``atoms``,
    ``walls``, ...); the caller, which knows the file, turns it into a located error."""

    section: tuple[str, ...] = ()

    def __init__(self, message: str, *keys: object):
        super().__init__(message)
        self.message = message
        self.keys = (*self.section, *keys)


class DirlError(Exception):
    """Root of every error caused by user input (files, flags, checkpoints). The message is
    sanitised: text quoted from a file cannot reach the terminal raw."""

    def __init__(self, message: str):
        message = sanitize(str(message))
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


CARET_WIDTH = 100
"""Characters of the offending line shown around the caret."""


def caret_block(text: str, line: int, col: int) -> str:
    """The offending line of ``text`` (1-based ``line``/``col``) with a caret under ``col``;
    a long line is cut to a window around ``col``, unprintable characters are escaped."""
    lines = text.splitlines() or [""]
    line = max(1, min(line, len(lines)))
    src = lines[line - 1]
    col = max(1, min(col, len(src) + 1))
    lo = max(0, col - 1 - CARET_WIDTH // 2)
    hi = lo + CARET_WIDTH
    head, tail = sanitize(src[lo : col - 1]), sanitize(src[col - 1 : hi])
    pre = "..." if lo > 0 else ""
    post = "..." if hi < len(src) else ""
    return f"    {pre}{head}{tail}{post}\n    {' ' * (len(pre) + len(head))}^"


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
        self.reason = sanitize(message)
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
    """Bad or conflicting command-line options (exit code 1, as every bad input)."""
