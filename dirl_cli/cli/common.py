"""Helpers shared by the commands: reading a task/spec file, output destinations."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from dirl_cli.errors import DirlError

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
        p = Path(path)
        try:  # as the user would type it, where it lies below the working folder
            p = p.resolve().relative_to(Path.cwd().resolve())
        except ValueError:
            pass
        err_console.print(f"note: {p}: this `kind: {env.kind}` env {what}", markup=False, highlight=False)


def read_text(path: Path) -> str:
    if not path.exists():
        raise DirlError(f"{path}: no such file")
    if path.is_dir():
        raise DirlError(f"{path}: is a directory")
    from dirl_cli.yamlio import read_text_bounded

    return read_text_bounded(path, what="text file")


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


def need_extra(module: str, extra: str, what: str) -> None:
    """A one-line error naming the pip extra when an optional dependency is missing."""
    from dirl_cli.extras import missing

    if missing(module):
        raise DirlError(
            f"{what} needs {module}, which the core install leaves out: "
            f'pip install "dirl[{extra}]"'
        )
