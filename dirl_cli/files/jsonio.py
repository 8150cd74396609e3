"""Bounded JSON reading for run manifests: a size limit, a nesting limit checked before
``json.loads`` (which would raise RecursionError on 100,000 ``[``), and every decoding
problem as a :class:`~dirl_cli.core.errors.CheckpointError` with the file's line and column."""

from __future__ import annotations

import errno
import json
import re
from pathlib import Path
from typing import Any

from dirl_cli.core.errors import CheckpointError

MAX_JSON_BYTES = 64 * 1024 * 1024
"""Largest manifest read (a 16-rooms run's manifest is ~100 kB)."""
MAX_JSON_DEPTH = 64
"""Deepest nesting of arrays and objects (a manifest nests at most 6 levels)."""

MAX_JSON_VALUES = 8_000_000
"""Most arrays, objects and separators (``[``, ``{``, ``,``) in one file: what a parse may
allocate is bounded by this count, not by the file's size (``[{},{},...]`` of 64 MiB would
be 21 M dicts, 1.4 GB), counted before anything is parsed (a manifest has a few thousand)."""

_TOKEN = re.compile(r'[\[\]{}"\\]')


def _too_deep(text: str, limit: int) -> int | None:
    """Offset of the first bracket nested deeper than ``limit`` (strings skipped), else None:
    one pass over the brackets, quotes and backslashes alone (each match is one character,
    so the pass takes constant memory however long a string is)."""
    depth = 0
    in_string = False
    skip = -1
    for m in _TOKEN.finditer(text):
        i = m.start()
        if i == skip:  # the character after a backslash
            continue
        c = text[i]
        if in_string:
            if c == "\\":
                skip = i + 1
            elif c == '"':
                in_string = False
        elif c == '"':
            in_string = True
        elif c in "[{":
            depth += 1
            if depth > limit:
                return i
        elif c in "]}":
            depth -= 1
    return None


def _line_col(text: str, offset: int) -> tuple[int, int]:
    line = text.count("\n", 0, offset) + 1
    return line, offset - (text.rfind("\n", 0, offset) + 1) + 1


def read_json(path: Path, what: str = "manifest", limit: int = MAX_JSON_BYTES) -> Any:
    """The JSON value in the regular file ``path``; a damaged, oversized (its size checked
    before it is read: at most ``limit`` bytes), too deeply nested or too many-valued file
    is a :class:`CheckpointError` naming the file and the place."""
    from dirl_cli.files import safeio

    try:
        raw = safeio.read_bytes(path, limit)
    except (OSError, ValueError) as e:
        if getattr(e, "errno", None) == errno.EFBIG:
            raise CheckpointError(
                f"{path}: corrupted {what} (larger than {limit // (1024 * 1024)} MiB)"
            ) from None
        raise CheckpointError(
            f"{path}: cannot read the {what} ({getattr(e, 'strerror', None) or e})"
        ) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise CheckpointError(f"{path}: corrupted {what} (not UTF-8 text)") from None
    values = text.count("[") + text.count("{") + text.count(",")
    if values > MAX_JSON_VALUES:
        raise CheckpointError(
            f"{path}: corrupted {what} (more than {MAX_JSON_VALUES:,} values and separators)"
        )
    deep = _too_deep(text, MAX_JSON_DEPTH) if values > MAX_JSON_DEPTH else None
    if deep is not None:
        line, col = _line_col(text, deep)
        raise CheckpointError(
            f"{path}:{line}:{col}: corrupted {what} (nested more than {MAX_JSON_DEPTH} levels)"
        )
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise CheckpointError(f"{path}:{e.lineno}:{e.colno}: corrupted {what} ({e.msg})") from None
    except RecursionError:  # unreachable after the depth check; kept as a refusal
        raise CheckpointError(f"{path}: corrupted {what} (nested too deeply)") from None
    except ValueError as e:  # an integer of more than 4300 digits
        raise CheckpointError(f"{path}: corrupted {what} ({e})") from None
