"""What ``dirl store ls``, ``du`` and ``gc`` do: a record's size and quick check (its JSON
and file hashes, no simulator), the records listed, and the cleaning of records unused
for a while, damaged ones, writers' leftovers and lock files nobody holds."""

from __future__ import annotations

import contextlib
import os
import stat
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dirl_cli.core.errors import CheckpointError
from dirl_cli.run import checkpoint as ck
from dirl_cli.store.edge_store import EdgeStore
from dirl_cli.store.keys import digest
from dirl_cli.store.locks import lock_is_held, remove_stale_lock
from dirl_cli.store.records import (
    FILES,
    FORMAT,
    INT_FIELDS,
    MAX_RECORD_BYTES,
    check_header,
    is_real_dir,
    is_regular,
    remove_path,
)

TEMP_GRACE_S = 3600.0
"""``dirl store gc`` leaves temporary folders younger than this (a writer may own them)."""


def dir_size(path: Path) -> int:
    """Bytes of the regular files under ``path``; no symlink is followed."""
    if not is_real_dir(path):
        return os.lstat(path).st_size if is_regular(path) else 0
    total = 0
    for top, _dirs, files in os.walk(path):  # followlinks=False
        for name in files:
            with contextlib.suppress(OSError):
                st = os.lstat(os.path.join(top, name))
                if stat.S_ISREG(st.st_mode):
                    total += st.st_size
    return total


@dataclass
class Listed:
    """One record as ``dirl store ls`` shows it (read without checking its tensors)."""

    path: Path
    size: int
    age_s: float
    data: dict[str, Any] | None
    problem: str = ""


def _quick_check(d: Path) -> tuple[dict[str, Any] | None, str]:
    """A record's JSON and the hashes of its files (no simulator: the tensors' content is
    checked when a run reads the record); (data, "") or (None, why it is damaged)."""
    from dirl_cli.files.jsonio import read_json

    try:
        if d.is_symlink():
            return None, "a symlink"
        if not is_regular(d / "record.json"):
            return None, "record.json is missing or not a regular file"
        data = read_json(d / "record.json", "edge record", MAX_RECORD_BYTES)
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            return None, "not an edge record"
        inputs = data.get("inputs")
        if data.get("key") != d.name or not isinstance(inputs, dict) or digest(inputs) != d.name:
            return None, "foreign (its inputs do not hash to its name)"
        for k in INT_FIELDS:
            v = data.get(k)
            if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                return None, f"`{k}` is missing or not a count"
        hashes = data.get("files")
        if not isinstance(hashes, dict) or sorted(hashes) != sorted(FILES):
            return None, "no file list"
        for name in FILES:
            p = d / name
            if not is_regular(p):
                return None, f"{name} is missing or changed"
            check_header(p, name, data)  # its size and header before its bytes are hashed
            if ck.sha256(p) != hashes[name]:
                return None, f"{name} is missing or changed"
        return data, ""
    except (CheckpointError, OSError, ValueError, TypeError) as e:
        return None, str(e).split(": ", 1)[-1][:80]


def list_records(store: EdgeStore, check: bool = True) -> list[Listed]:
    now = time.time()
    out = []
    for d in store.records():
        try:
            age = now - (d / "record.json").stat().st_mtime
        except OSError:
            age = now - d.lstat().st_mtime
        data, problem = _quick_check(d) if check else (None, "")
        out.append(Listed(d, dir_size(d), max(0.0, age), data, problem))
    return out


@dataclass
class Cleaned:
    """What ``dirl store gc`` removed (or would remove, with ``dry_run``)."""

    records: list[Path] = field(default_factory=list)
    damaged: list[Path] = field(default_factory=list)
    temporary: list[Path] = field(default_factory=list)
    locks: list[Path] = field(default_factory=list)
    bytes: int = 0
    kept: list[tuple[Path, str]] = field(default_factory=list)
    """What could not be removed (a read-only or immutable store), and why."""


def collect(store: EdgeStore, older_than_s: float | None, dry_run: bool = False) -> Cleaned:
    """Remove records unused for ``older_than_s`` (None: none by age), damaged records,
    temporary folders of writers that died (older than :data:`TEMP_GRACE_S`, their key's
    lock free) and lock files nobody holds."""
    out = Cleaned()
    now = time.time()
    for item in list_records(store):
        if item.problem:
            if not lock_is_held(store.lock_path(item.path.name)):
                out.damaged.append(item.path)
                out.bytes += item.size
        elif older_than_s is not None and item.age_s > older_than_s:
            out.records.append(item.path)
            out.bytes += item.size
    for p in store.leftovers():
        if p.name.endswith(".lock"):
            continue
        key = p.name.split("-")[1] if p.name.count("-") >= 2 else ""
        try:
            age = now - p.lstat().st_mtime
        except OSError:
            continue
        if age > TEMP_GRACE_S and not (key and lock_is_held(store.lock_path(key))):
            out.temporary.append(p)
            out.bytes += dir_size(p)
    if dry_run:
        out.locks = [
            p
            for p in store.leftovers()
            if p.name.endswith(".lock") and (not is_regular(p) or not lock_is_held(p))
        ]
        return out
    for p in out.records + out.damaged:
        key = p.name
        with store.lock(key):  # no reader or writer of the key in between
            remove_path(p)
    for p in out.temporary:
        remove_path(p)
    out.locks = _remove_free_locks(store)
    for group in (out.records, out.damaged, out.temporary, out.locks):
        for p in list(group):
            if os.path.lexists(p):  # rmtree and unlink failed quietly: say so, not "removed"
                group.remove(p)
                out.kept.append((p, _why_kept(p)))
                out.bytes -= dir_size(p) if group is not out.locks else 0
    return out


def _why_kept(path: Path) -> str:
    """Why ``path`` could not be removed, in words (its folder's write permission)."""
    parent = path.parent if not is_real_dir(path) else path
    if not os.access(path.parent, os.W_OK) or not os.access(parent, os.W_OK):
        return "permission denied: the store is read-only"
    return "it could not be removed (an immutable file or a busy folder)"


def _remove_free_locks(store: EdgeStore) -> list[Path]:
    """Remove the lock files nobody holds, and lock entries that are no regular file (a
    symlink is removed, never followed); one warning for an entry that cannot go."""
    gone = []
    for p in list(store.leftovers()):
        if not p.name.endswith(".lock"):
            continue
        try:
            if not is_regular(p):
                remove_path(p)
                gone.append(p)
            elif remove_stale_lock(p):
                gone.append(p)
        except OSError as e:
            store.warn(f"edge store: cannot remove {p} ({e.strerror or e})")
    return gone


def parse_age(text: str) -> float:
    """``30d``, ``12h``, ``90m``, ``45s``, ``2w`` -> seconds (ValueError otherwise)."""
    import re

    m = re.fullmatch(r"\s*(\d+(?:\.\d+)?)\s*([smhdw])\s*", text or "")
    if not m:
        raise ValueError(text)
    unit = {"s": 1, "m": 60, "h": 3600, "d": 86400, "w": 7 * 86400}[m.group(2)]
    return float(m.group(1)) * unit
