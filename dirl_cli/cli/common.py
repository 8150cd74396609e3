"""Helpers shared by the commands: reading a task/spec file, output destinations."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from dirl_cli.errors import ConfigError, DirlError

# markup off: user text (task names, predicates, paths) is printed as it is
console = Console(soft_wrap=True, markup=False, highlight=False)
err_console = Console(stderr=True, soft_wrap=True, markup=False, highlight=False)


TrustCode = Annotated[
    bool,
    typer.Option(
        "--trust-code",
        help="Allow the run's `kind: gymnasium` env, which imports and calls Python code "
        "named in its env.yaml (only for runs whose author you trust; docs/security.md).",
    ),
]


def say_imports(env, path) -> None:
    """One line on stderr when a user's own env file makes dirl import their code."""
    from dirl_cli.integrity import code_it_runs

    what = code_it_runs(env)
    if what is not None:
        err_console.print(f"note: {path}: this `kind: gymnasium` env {what}")


def read_text(path: Path) -> str:
    if not path.exists():
        raise DirlError(f"{path}: no such file")
    if path.is_dir():
        raise DirlError(f"{path}: is a directory")
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ConfigError("not a UTF-8 text file", path=path) from None


def is_run_dir(path: Path) -> bool:
    return path.is_dir() and (path / "manifest.json").exists()


def write_output(text: str, out: Path | None) -> None:
    if out is None:
        import sys

        sys.stdout.write(text)
        return
    from dirl_cli.checkpoint import atomic_write_text

    try:
        atomic_write_text(out, text)
    except OSError as e:
        raise DirlError(f"{out}: cannot write ({e.strerror})") from None
    err_console.print(f"wrote {out}")
