"""Edge keys: the one JSON text of an edge's inputs and its SHA-256, the seed words its
random streams derive from, the code and world identity that go into the inputs, and
:class:`EdgeKey` (:func:`make_key`)."""

from __future__ import annotations

import hashlib
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

EDGE_VERSION = 1
"""Bumped whenever training an edge changes (its learner, reward, estimate, random streams):
every key changes with it, so no record of an older dirl is reused."""


def canonical(obj: Any) -> bytes:
    """The one JSON text of ``obj`` that is hashed (sorted keys, no spaces, no NaN)."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def digest(obj: Any) -> str:
    return hashlib.sha256(canonical(obj)).hexdigest()


def key_words(key: str) -> list[int]:
    """The key's first four 32-bit words: the seed material of the edge's random streams."""
    raw = bytes.fromhex(key[:32])
    return [int.from_bytes(raw[i : i + 4], "big") for i in range(0, 16, 4)]


def _module_files(name: str) -> list[Path]:
    """The source files of module ``name`` (all ``.py`` files of a package), found without
    importing anything new: the module is imported by the time a simulator exists."""
    import importlib.util

    mod = sys.modules.get(name)
    origin = getattr(mod, "__file__", None) if mod is not None else None
    if origin is None:
        try:
            spec = importlib.util.find_spec(name) if "." not in name else None
        except (ImportError, ValueError):
            spec = None
        origin = spec.origin if spec is not None and spec.has_location else None
    if not origin:
        return []
    p = Path(origin)
    if p.name != "__init__.py":
        return [p]
    files = sorted(q for q in p.parent.rglob("*.py") if q.is_file())
    return files[:5000]


def code_digest(modules: list[str]) -> dict[str, str]:
    """sha256 over each named module's source files (``""``: no file found, e.g. builtin)."""
    out: dict[str, str] = {}
    for name in sorted(set(modules)):
        h = hashlib.sha256()
        files = _module_files(name)
        root = files[0].parent if files else None
        for f in files:
            h.update(str(f.relative_to(root) if root else f.name).encode() + b"\0")
            try:
                h.update(f.read_bytes())
            except OSError:
                h.update(b"unreadable")
        out[name] = h.hexdigest() if files else ""
    return out


STATE_FIELDS = ("state", "state_attributes", "pool")
"""Env-file fields that say how states are saved and how many copies hold them, not how
the world moves: left out of the identity the random streams derive from."""


def world_identity(env: Any, start_mode: str, streams: bool = False) -> dict[str, Any]:
    """What makes a world the same world: its definition (without its name, which labels
    it), the sha256 of every Python module it loads (a factory, a plugin, a predicates
    module: editing one invalidates its edges), the simulator libraries' versions, and
    whether states are restored or replayed. ``streams``: the identity edge random streams
    derive from, the same for a world whose states are restored and for the same world
    replayed (:data:`STATE_FIELDS` left out, ``restore``), so both learn the same policies."""
    from importlib.metadata import PackageNotFoundError, version

    from dirl_cli.envs.defs import OPTIONAL_FIELDS
    from dirl_cli.envs.registry import env_kind
    from dirl_cli.files.dataclass_yaml import to_plain
    from dirl_cli.run.integrity import code_modules

    drop = ("name", "description", *(STATE_FIELDS if streams else ()))
    definition = {
        k: v
        for k, v in to_plain(env).items()
        if k not in drop and not (k in OPTIONAL_FIELDS and v is None)
    }
    libs: dict[str, str] = {}
    for dist in env_kind(env).libraries:  # the simulator libraries the kind declares
        try:
            libs[dist] = version(dist)
        except PackageNotFoundError:
            continue
    from dirl_cli.envs.worldfiles import digests

    out = {
        "kind": env.kind,
        "definition": definition,
        "code": code_digest(code_modules(env)),
        "libraries": libs,
        "start_mode": "restore" if streams else start_mode,
    }
    files = digests(env)  # only worlds whose kwargs name files: other keys are unchanged
    if files:
        out["files"] = files
    return out


@dataclass(frozen=True)
class EdgeKey:
    """One edge's key: ``inputs`` (what is hashed), ``key`` (the record's name),
    ``stream`` (what its random streams derive from: the key of its first attempt as if
    the world restored states; a replay-mode edge learns what the restore-mode edge does),
    ``storable`` (False when a start state came from an edge that has no key, in a run
    written before the store)."""

    inputs: dict[str, Any]
    key: str
    stream: str
    storable: bool = True

    def retry(self, attempt: int, episodes: int) -> EdgeKey:
        """The key of a fresh-seed retry: its own record, the first attempt's streams."""
        inputs = {**self.inputs, "attempt": attempt, "episodes": episodes}
        return EdgeKey(inputs, digest(inputs), self.stream, self.storable)


def make_key(
    inputs: dict[str, Any], stream_inputs: dict[str, Any], storable: bool = True
) -> EdgeKey:
    key = digest(inputs)
    stream = key if stream_inputs == inputs else digest(stream_inputs)
    return EdgeKey(inputs, key, stream, storable)


# ------------------------------------------------------------------ records
