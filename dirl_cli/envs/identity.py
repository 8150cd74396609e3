"""An environment's identity across a run's life: the name recorded at training.

An env file without ``name:`` is named after its file's stem when a task loads it. A run
keeps its copy as ``env.yaml``, whose stem is ``env``; so the copy is written with the
name in it (:func:`named_env_text`), and a run written before that is read back with the
name its manifest recorded (:func:`recorded_name`). Pure text and data: no numpy.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from dirl_cli.files.yamlio import load_yaml

__all__ = ["missing_env_path", "named_env_text", "recorded_name"]


def _has_name(text: str) -> bool | None:
    """Whether the YAML mapping in ``text`` has a non-empty ``name``; None if unreadable."""
    try:
        data = load_yaml("env.yaml", text=text).data
    except Exception:
        return None
    if not isinstance(data, dict):
        return None
    return bool(data.get("name"))


def named_env_text(text: str, name: str) -> str:
    """``text`` (an env file) with ``name: NAME`` added when it has no name of its own.

    The line goes before the first line that is not a comment or blank (after a ``---``
    document start); where that does not give the same mapping plus the name (a flow
    mapping, say), the mapping is written out again under a comment.
    """
    has = _has_name(text)
    if has is None or has:
        return text
    line = f"name: {yaml.safe_dump(name, default_style=None).splitlines()[0]}\n"
    lines = text.splitlines(keepends=True)
    at = 0
    while at < len(lines) and (not lines[at].strip() or lines[at].lstrip().startswith("#")):
        at += 1
    if at < len(lines) and lines[at].startswith("---"):
        at += 1
    candidate = "".join(lines[:at]) + line + "".join(lines[at:])
    want = dict(load_yaml("env.yaml", text=text).data)
    want["name"] = name
    try:
        if load_yaml("env.yaml", text=candidate).data == want:
            return candidate
    except Exception:
        pass
    return "# written by dirl from the task's env file, with its name\n" + yaml.safe_dump(
        want, sort_keys=False
    )


def recorded_name(env_text: str, record_env: dict[str, Any], loaded_name: str) -> str:
    """The name a run's env is known by: its ``env.yaml``'s own ``name:``, else (a run
    written before the copy carried it) the name the manifest recorded at training."""
    if _has_name(env_text):
        return loaded_name
    name = record_env.get("name") if isinstance(record_env, dict) else None
    return str(name) if isinstance(name, str) and name else loaded_name


def _shown(path: Path) -> str:
    """``path`` relative to the current directory when it is under it, else absolute."""
    try:
        return str(path.relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def missing_env_path(name: str, resolved: Path, task_path: Path) -> str:
    """The message for ``env: PATH`` naming no file: the clean path looked at, the folder
    it is relative to, and the env files beside it."""
    from dirl_cli.core.errors import did_you_mean

    folder = resolved.parent
    beside = sorted(p.name for p in folder.glob("*.y*ml")) if folder.is_dir() else []
    hint = did_you_mean(resolved.name, beside) if beside else ""
    if not hint:
        stem = Path(name).stem
        hint = (
            f"; `env:` is a path relative to the task file's folder, or the name of a file "
            f"in envs/ without `.yaml` (`env: {stem}`)"
        )
    return (
        f"environment file `{name}` not found (looked for {_shown(resolved)}, relative to "
        f"{_shown(task_path.parent.resolve()) or '.'}/){hint}"
    )
