"""Bounded JSON reading for run manifests: a size limit, a nesting limit checked before
``json.loads`` (which would raise RecursionError on 100,000 ``[``), and every decoding
problem as a :class:`~dirl_cli.core.errors.CheckpointError` with the file's line and column."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from dirl_cli.core.errors import CheckpointError

MAX_JSON_BYTES = 64 * 1024 * 1024
"""Largest manifest read (a 16-rooms run's manifest is ~100 kB)."""
MAX_JSON_DEPTH = 64
"""Deepest nesting of arrays and objects (a manifest nests at most 6 levels)."""

_STRING = re.compile(r'"(?:[^"\\]|\\.)*"', re.DOTALL)
_BRACKET = re.compile(r"[\[\]{}]")


def _too_deep(text: str, limit: int) -> int | None:
    """Offset of the first bracket nested deeper than ``limit`` (strings skipped), else None."""
    depth = 0
    pos = 0
    for s in _STRING.finditer(text):
        depth, hit = _scan(text, pos, s.start(), depth, limit)
        if hit is not None:
            return hit
        pos = s.end()
    return _scan(text, pos, len(text), depth, limit)[1]


def _scan(text: str, lo: int, hi: int, depth: int, limit: int) -> tuple[int, int | None]:
    for m in _BRACKET.finditer(text, lo, hi):
        depth += 1 if m.group() in "[{" else -1
        if depth > limit:
            return depth, m.start()
    return depth, None


def _line_col(text: str, offset: int) -> tuple[int, int]:
    line = text.count("\n", 0, offset) + 1
    return line, offset - (text.rfind("\n", 0, offset) + 1) + 1


def read_json(path: Path, what: str = "manifest") -> Any:
    """The JSON value in ``path``; a damaged, oversized or too deeply nested file is a
    :class:`CheckpointError` naming the file and the place."""
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_JSON_BYTES + 1)
    except (OSError, ValueError) as e:
        raise CheckpointError(
            f"{path}: cannot read the {what} ({getattr(e, 'strerror', None) or e})"
        ) from None
    if len(raw) > MAX_JSON_BYTES:
        raise CheckpointError(
            f"{path}: corrupted {what} (larger than {MAX_JSON_BYTES // (1024 * 1024)} MiB)"
        )
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise CheckpointError(f"{path}: corrupted {what} (not UTF-8 text)") from None
    deep = _too_deep(text, MAX_JSON_DEPTH)
    if deep is not None:
        line, col = _line_col(text, deep)
        raise CheckpointError(
            f"{path}:{line}:{col}: corrupted {what} (nested more than {MAX_JSON_DEPTH} levels)"
        )
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise CheckpointError(f"{path}:{e.lineno}:{e.colno}: corrupted {what} ({e.msg})") from None
    except ValueError as e:  # an integer of more than 4300 digits
        raise CheckpointError(f"{path}: corrupted {what} ({e})") from None
