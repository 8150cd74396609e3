"""Files a world reads that its env file only names (a MuJoCo ``xml_file`` in ``kwargs``).

Such a file is part of the world: changing it (gravity -9.81 -> -300) changes what every
policy learned there does. So each file an env's ``kwargs`` names is hashed (read as a
regular file of at most :data:`MAX_BYTES`, never a FIFO or a device) into the world's
identity (the edge store key: :func:`dirl_cli.store.world_identity`) and into the run's
record (``world_files`` in ``manifest.json``), and a run whose file changed since training
is refused. A run's env.yaml is data anyone may have written: a path it names outside the
run is not opened without ``--trust-code`` (:func:`require_inside`).

Only worlds whose ``kwargs`` name files get a ``files`` entry in their identity: every
other world (every shipped task) keeps its store keys.

A ``kwargs`` string of the form ``module:attr`` (``GymV26Environment-v0``'s ``env_id:
"mod:X-v0"``) names code its entry point may import: :func:`module_refs` lists them and
:mod:`dirl_cli.run.integrity` treats them as code (``--trust-code`` from a run).
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path
from typing import Any

from dirl_cli.core.errors import CheckpointError, DirlError

MAX_BYTES = 64 * 1024 * 1024
"""Largest file a world's kwargs may name (a MuJoCo model is at most a few MB)."""
MAX_STRINGS = 1000
"""Most kwargs strings looked at (kwargs are a handful of settings)."""
_SUFFIXES = frozenset(
    ".xml .mjcf .urdf .sdf .json .yaml .yml .npy .npz .obj .stl .msh .png .txt .csv .pkl .pt".split()
)
_MODULE_REF = re.compile(r"[A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*:[A-Za-z_][\w.\-/]*")


def _strings(value: Any, key: str, out: list[tuple[str, str]]) -> None:
    todo = [(key, value)]
    while todo and len(out) < MAX_STRINGS:
        k, v = todo.pop()
        if isinstance(v, str):
            out.append((k, v))
        elif isinstance(v, dict):
            todo.extend((f"{k}.{kk}", vv) for kk, vv in v.items())
        elif isinstance(v, list | tuple):
            todo.extend((f"{k}[{i}]", vv) for i, vv in enumerate(v))


def kwarg_strings(env: Any) -> list[tuple[str, str]]:
    """(``kwargs.KEY``, string) for every string in the env's ``kwargs`` (none: no kwargs)."""
    kwargs = getattr(env, "kwargs", None)
    if not isinstance(kwargs, dict) or not kwargs:
        return []
    out: list[tuple[str, str]] = []
    _strings(kwargs, "kwargs", out)
    return sorted(out)


def module_refs(env: Any) -> list[tuple[str, str]]:
    """kwargs strings that name code (``module:attr``, or an id with a module prefix)."""
    return [(k, s) for k, s in kwarg_strings(env) if _MODULE_REF.fullmatch(s)]


def _looks_like_path(text: str) -> bool:
    if not text or len(text) > 4096 or "\0" in text or _MODULE_REF.fullmatch(text):
        return False
    if text.startswith(("/", "~", "./", "../")) or "/" in text or os.sep in text:
        return True
    if Path(text).suffix.lower() in _SUFFIXES:
        return True
    try:
        return os.path.lexists(text)
    except (OSError, ValueError):
        return False


def named_paths(env: Any) -> list[tuple[str, str]]:
    """(``kwargs.KEY``, path) for every kwargs string that names a file (a path: absolute,
    with a folder, a model file's suffix, or an existing entry), as the env is given it
    (relative to the current folder, as gymnasium opens it)."""
    return [(k, s) for k, s in kwarg_strings(env) if _looks_like_path(s)]


def file_sha256(path: str, key: str = "kwargs") -> str:
    """SHA-256 of the file ``path`` names ("" when there is none): a regular file of at most
    :data:`MAX_BYTES`, or a one-line :class:`DirlError`."""
    from dirl_cli.files import safeio

    p = Path(os.path.expanduser(path))
    if not os.path.lexists(p):
        return ""
    try:
        with safeio.opened(p, MAX_BYTES) as f:
            h = hashlib.sha256()
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
    except OSError as e:
        raise DirlError(
            f"{path}: the file `{key}` names cannot be read as the world's file "
            f"({e.strerror or e}); name a regular file of at most {MAX_BYTES >> 20} MiB"
        ) from None
    return h.hexdigest()


def digests(env: Any) -> dict[str, str]:
    """{path: sha256} of every file the env's kwargs name ("" for a path with no file)."""
    return {path: file_sha256(path, key) for key, path in named_paths(env)}


def require_inside(env: Any, run_dir: Path, trust_code: bool, where: Path) -> None:
    """A run's env.yaml may name files only inside the run, unless ``--trust-code``."""
    if trust_code:
        return
    root = Path(run_dir).resolve()
    for key, path in named_paths(env):
        try:
            real = Path(os.path.expanduser(path)).resolve()
        except (OSError, RuntimeError):
            real = None
        if real is None or (real != root and root not in real.parents):
            raise CheckpointError(
                f"{where}: `{key}` names the file {path!r}, outside the run directory; "
                "nothing has been opened. A run's env.yaml is data anyone could have "
                "written: if you trust the run's author and that file, pass --trust-code"
            )


def check_unchanged(recorded: dict[str, str] | None, env: Any, where: Path) -> None:
    """The files the env names have the hashes the run recorded (runs written before
    ``world_files`` was kept, and worlds that name no files, skip this)."""
    now = digests(env)  # each a regular file of bounded size, recorded or not
    if not recorded:
        return
    for path, want in recorded.items():
        if now.get(path) != want:
            raise CheckpointError(
                f"{path}: changed since training (named by {where}'s kwargs; its SHA-256 is "
                "not the one in manifest.json): the run's policies were learned in the "
                "original world; restore the file, or train in a new run"
            )
