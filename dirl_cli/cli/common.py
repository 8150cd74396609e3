"""Helpers shared by the commands: reading a task/spec file, output destinations."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Annotated, Literal

import typer
from rich.console import Console

from dirl_cli.cli.helptext import DirlCommand
from dirl_cli.core.errors import DirlError, UsageError

# markup off: user text (task names, predicates, paths) is printed as it is


class SafeConsole(Console):
    """A console that writes no text raw: every string it renders (a printed line, a table
    cell) goes through :func:`dirl_cli.core.errors.sanitize` first, so text read from a run, a
    store or a task (ANSI escapes, CR, BEL, bidirectional overrides) cannot drive the
    terminal in any command. Fields printed inside one line use ``errors.one_line`` too."""

    def render_str(self, text: str, **kwargs):  # type: ignore[override]
        from dirl_cli.core.errors import sanitize

        return super().render_str(sanitize(text), **kwargs)


console = SafeConsole(soft_wrap=True, markup=False, highlight=False)
err_console = SafeConsole(stderr=True, soft_wrap=True, markup=False, highlight=False)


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
    from dirl_cli.run.integrity import code_it_runs

    what = code_it_runs(env)
    if what is not None:
        p = Path(path)
        try:  # as the user would type it, where it lies below the working folder
            p = p.resolve().relative_to(Path.cwd().resolve())
        except ValueError:
            pass
        err_console.print(
            f"note: {p}: this `kind: {env.kind}` env {what}", markup=False, highlight=False
        )


def read_text(path: Path) -> str:
    if not path.exists():
        raise DirlError(f"{path}: no such file")
    if path.is_dir():
        raise DirlError(f"{path}: is a directory")
    from dirl_cli.files.yamlio import read_text_bounded

    return read_text_bounded(path, what="text file")


def is_run_dir(path: Path) -> bool:
    from dirl_cli.run.run import Run

    return path.is_dir() and Run(path).has_record


def write_output(text: str, out: Path | None) -> None:
    if out is None:
        import sys

        from dirl_cli.core.errors import escape_controls

        sys.stdout.write(escape_controls(text))  # a name from a run cannot drive the terminal
        return
    from dirl_cli.run.checkpoint import atomic_write_text

    try:
        atomic_write_text(out, text)
    except OSError as e:
        raise DirlError(f"{out}: cannot write ({e.strerror})") from None
    err_console.print(f"wrote {out}")


def need_extra(module: str, extra: str, what: str) -> None:
    """A one-line error naming the pip extra when an optional dependency is missing."""
    from dirl_cli.core.extras import missing, problem

    if missing(module):
        why = (
            "which the core install leaves out"
            if problem(module) == "not installed"
            else (f"which is {problem(module)}")
        )
        raise DirlError(f'{what} needs {module}, {why}: pip install "dirl[{extra}]"')


StoreDir = Annotated[
    Path | None,
    typer.Option(
        "--store",
        help="Edge store folder: DiRL reuses the edges it holds and adds the ones it trains "
        "(default: $DIRL_STORE, else $XDG_CACHE_HOME/dirl/edges or ~/.cache/dirl/edges; "
        "docs/edge-store.md).",
        show_default=False,
    ),
]
NoStore = Annotated[bool, typer.Option("--no-store", help="Use no edge store: train every edge.")]

TensorBoardDir = Annotated[
    Path | None,
    typer.Option(
        "--tensorboard",
        help="Also write the run's curves as TensorBoard event files in DIR/<run name> while "
        'it trains (`tensorboard --logdir DIR`; needs pip install "dirl[tensorboard]").',
        show_default=False,
    ),
]


def edge_store(store: Path | None, no_store: bool, method: str | None = None):
    """The edge store of ``--store DIR`` / ``--no-store`` / the default (``dirl_cli.store``),
    or None; with ``method``, a method that uses no store gets None (and one line when the
    user named a store for it)."""
    from dirl_cli.core.errors import UsageError
    from dirl_cli.core.registry import METHODS
    from dirl_cli.store import ENV_VAR, EdgeStore, default_dir

    if store is not None and no_store:
        raise UsageError("--store and --no-store exclude each other")
    if method is not None and method in METHODS and not METHODS[method].edge_store:
        if store is not None:
            err_console.print(
                f"note: --store is not used: method {method} trains no edges from their keys "
                "(only dirl reuses edges)",
                markup=False,
                highlight=False,
            )
        return None
    if no_store:
        return None
    root = store if store is not None else default_dir()
    if root is None:
        return None

    def warn(text: str) -> None:
        err_console.print(f"warning: {text}", markup=False, highlight=False)

    s = EdgeStore(root, warn=warn)
    s.note = lambda text: err_console.print(text, markup=False, highlight=False)
    try:
        s.check_root()
    except DirlError as e:
        hint = "" if store is not None else f" (the default store; set {ENV_VAR} or pass --store)"
        raise DirlError(f"{e}{hint}") from None
    try:
        s.open_for_writing()
    except OSError as e:
        why = e.strerror or str(e)
        if store is not None:
            raise DirlError(
                f"{s.root}: cannot be used as an edge store ({why}); give a folder you can "
                "write, or --no-store"
            ) from None
        warn(
            f"edge store: the default store {s.root} cannot be created ({why}); training "
            f"without it (set {ENV_VAR} to another folder, or off)"
        )
        return None
    return s


def note_unused_store(store: Path | None, jobs: list) -> None:
    """One line when ``--store`` was given and no job's method uses the edge store."""
    if store is not None and not any(j.store for j in jobs):
        err_console.print(
            "note: --store is not used: none of these methods trains edges from their keys "
            "(only dirl reuses edges)",
            markup=False,
            highlight=False,
        )


def int_list(text: str, what: str) -> list[int]:
    """``0-4`` or ``0,2,5`` (or both: ``0-2,7``) as a list of non-negative integers."""
    out: list[int] = []
    for part in text.split(","):
        lo, dash, hi = part.strip().partition("-")
        try:
            a = int(lo)
            b = int(hi) if dash else a
        except ValueError:
            raise UsageError(f"{what}: `{part}` is not a number or a range like 0-4") from None
        if a < 0 or b < a:
            raise UsageError(f"{what}: `{part}` is not a non-negative range")
        if b - a > 10_000:
            raise UsageError(f"{what}: `{part}` is too long a range")
        out.extend(range(a, b + 1))
    return out


# The options `dirl sweep` and `dirl compare` share (a grid of jobs run on a backend). Each
# is declared once here; a command adds its own beside them.
GridTasks = Annotated[
    list[Path], typer.Argument(metavar="TASK", help="Task files (YAML).", show_default=False)
]
GridBackend = Annotated[
    Literal["ray", "process", "serial"] | None,
    typer.Option(
        "--backend",
        help="Where the jobs run (default: ray if it is installed, else process).",
        show_default=False,
    ),
]
GridJobs = Annotated[
    int | None,
    typer.Option(
        "--jobs", help="Jobs at once on this machine (default: CPU count).", show_default=False
    ),
]
GridEvalEpisodes = Annotated[
    int | None,
    typer.Option(
        "--eval-episodes",
        help="Final eval rollouts of each job (default: the task's eval.episodes).",
        show_default=False,
    ),
]
GridStoreDir = Annotated[
    Path | None,
    typer.Option(
        "--store",
        help="Edge store folder for every DiRL job (a shared path on a Ray cluster; default: "
        "$DIRL_STORE, else ~/.cache/dirl/edges); jobs that need the same edge train it once.",
        show_default=False,
    ),
]
GridQuiet = Annotated[bool, typer.Option("--quiet", "-q", help="Print only the summary.")]


_NUMBER = re.compile(r"-\d+|-\d*\.\d+")


def join_spaced(args: list[str], names: tuple[str, ...]) -> list[str]:
    """``--seeds 0 1 2`` as ``--seeds 0,1,2`` for each option in ``names``: it takes the
    values that follow it, up to the next option (a negative number is a value); without
    one it is a usage error."""
    out: list[str] = []
    i = 0
    while i < len(args):
        a = args[i]
        out.append(a)
        i += 1
        if a == "--":
            out += args[i:]
            break
        if a in names:
            values = []
            while i < len(args) and (not args[i].startswith("-") or _NUMBER.fullmatch(args[i])):
                values.append(args[i])
                i += 1
            if not values:
                raise UsageError(f"{a} takes at least one value")
            out.append(",".join(values))
    return out


def spaced_lists(*names: str) -> type[DirlCommand]:
    """A command class (``cls=``) whose options ``names`` take a list of values after them,
    spaces and commas alike (``--seeds 0 1 2``, ``--seeds 0,1,2``); the command receives
    them comma-joined."""

    class SpacedLists(DirlCommand):
        def parse_args(self, ctx, args: list[str]) -> list[str]:
            try:
                joined = join_spaced(list(args), names)
            except UsageError as e:
                raise UsageError(f"{e} (see `{ctx.command_path} --help`)") from None
            return super().parse_args(ctx, joined)

    return SpacedLists
