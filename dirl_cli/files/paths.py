"""Paths named inside files (``env:``, ``spec_file:``): checked before the OS sees them.

A NUL byte, a character the file system cannot encode (a lone surrogate from a YAML
``"\\ud800"`` escape) or a symlink loop becomes a located :class:`~dirl_cli.core.errors.ConfigError`, never a
ValueError, UnicodeEncodeError or RuntimeError.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from dirl_cli.files.yamlio import Located

MAX_PATH_CHARS = 4096
"""Linux's PATH_MAX."""


def check_path_text(text: str, loc: Located, *keys: Any) -> None:
    """Refuse a path string the OS cannot take."""
    if "\x00" in text:
        raise loc.error("a path cannot contain a NUL character", *keys)
    if len(text) > MAX_PATH_CHARS:
        raise loc.error(f"a path of {len(text):,} characters (at most {MAX_PATH_CHARS})", *keys)
    try:
        os.fsencode(text)
    except UnicodeEncodeError:
        raise loc.error("a path with a character the file system cannot encode", *keys) from None


def probe(path: Path, loc: Located, *keys: Any) -> tuple[Path, bool]:
    """(``path`` resolved, whether it is a file); a symlink loop or an unreadable path is a
    located error."""
    try:
        resolved = path.resolve()
        return resolved, resolved.is_file()
    except RuntimeError:  # Python < 3.13: "Symlink loop from ..."
        raise loc.error(f"`{path}` is a symlink loop", *keys) from None
    except OSError as e:
        if e.errno == 40:  # ELOOP
            raise loc.error(f"`{path}` is a symlink loop", *keys) from None
        raise loc.error(f"cannot look at `{path}`: {e.strerror or e}", *keys) from None
