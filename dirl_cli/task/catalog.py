"""The worlds and example tasks shipped inside the package (``dirl_cli/data/``).

They are package data, so ``env: rooms9`` resolves from any folder after ``pip install``;
in a checkout the top-level ``envs/`` and ``specs/`` are links to the same files. Found with
:mod:`importlib.resources`; no YAML is parsed here except a file's one-line ``description``.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from dirl_cli.core.errors import DirlError, did_you_mean


def data_dir() -> Path:
    """``dirl_cli/data`` of the installed package (a real folder: wheels install unzipped)."""
    return Path(str(files("dirl_cli") / "data"))


def shipped_envs() -> dict[str, Path]:
    """Env name -> its env file, for every world shipped with dirl."""
    return {p.stem: p for p in sorted((data_dir() / "envs").glob("*.yaml"))}


def shipped_env(name: str) -> Path | None:
    """The shipped env file called ``name``, or None."""
    return shipped_envs().get(name)


def shipped_tasks() -> dict[str, Path]:
    """``group/name`` (e.g. ``rooms9/phi5``) -> its task file, for every shipped example task."""
    root = data_dir() / "specs"
    return {f"{p.parent.name}/{p.stem}": p for p in sorted(root.glob("*/*.yaml"))}


def shipped_task(name: str) -> Path:
    """The shipped task ``group/name``; a one-line error with the closest name otherwise."""
    tasks = shipped_tasks()
    key = name.removesuffix(".yaml")
    if key not in tasks:
        raise DirlError(
            f"no example task `{name}`{did_you_mean(key, tasks)} (see `dirl envs --tasks`)"
        )
    return tasks[key]


def _top_key(path: Path, key: str) -> str:
    """The top-level ``key:`` of a YAML file, as text ("" when it has none or is unreadable)."""
    import yaml

    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return ""
    return str(data.get(key) or "") if isinstance(data, dict) else ""


def description(path: Path) -> str:
    """The ``description:`` line of an env or task file (empty when it has none)."""
    return _top_key(path, "description")


def kind(path: Path) -> str:
    """The ``kind:`` of an env file ("" when unreadable)."""
    return _top_key(path, "kind")
