"""The ``dirl`` command. One file per command; each is thin: options -> library -> rich output.

Every :class:`~dirl_cli.core.errors.DirlError` ends as a message on stderr and exit code 1
(never a traceback), and so do usage errors (bad or missing flags and arguments,
conflicting options: click's ``UsageError`` and :class:`~dirl_cli.core.errors.UsageError`), whose
message also points to the command's ``--help``; Ctrl-C exits 130 after training saved what
it had.
"""

from __future__ import annotations

import gc
import sys

import typer

from dirl_cli.cli.helptext import DirlTyper
from dirl_cli.core.errors import DirlError, UsageError, sanitize

try:  # typer >= 0.26 vendors click
    from typer._click import exceptions as _cx
except ImportError:  # pragma: no cover - older typer on top of click
    import click.exceptions as _cx

_NoArgsIsHelp = getattr(_cx, "NoArgsIsHelpError", ())


class _App(DirlTyper):
    _gc_frozen = False

    def __call__(self, *args, **kwargs):
        if not _App._gc_frozen:
            # What is alive now (the modules, typer's and dirl's tables) lives as long as
            # the process: moved out of the collector's generations once, the collections
            # that training's allocations trigger no longer walk it (a 9-rooms run spent
            # about 0.06 s of its CPU in them, half with this; docs/benchmarks.md,
            # "Rooms: CPU per env step, third pass")
            gc.freeze()
            _App._gc_frozen = True
        kwargs.setdefault("standalone_mode", False)
        try:
            rv = typer.main.get_command(self)(*args, **kwargs)
        except _NoArgsIsHelp:
            sys.exit(0)  # typer has printed the help already
        except _cx.UsageError as e:
            cmd = e.ctx.command_path if e.ctx is not None else "dirl"
            sys.stderr.write(sanitize(f"error: {e.format_message()} (see `{cmd} --help`)") + "\n")
            sys.exit(1)
        except typer.Abort:
            sys.stderr.write("interrupted\n")
            sys.exit(130)
        except KeyboardInterrupt:
            sys.stderr.write("interrupted\n")
            sys.exit(130)
        except typer.Exit as e:
            sys.exit(e.exit_code)
        except UsageError as e:
            sys.stderr.write(f"error: {e}\n")
            sys.exit(1)
        except DirlError as e:
            sys.stderr.write(f"error: {e}\n")
            sys.exit(1)
        except OSError as e:  # a path we cannot create, read or write
            where = f"{e.filename}: " if e.filename else ""
            sys.stderr.write(sanitize(f"error: {where}{e.strerror or e}") + "\n")
            sys.exit(1)
        if isinstance(rv, int) and rv:
            sys.exit(rv)
        return rv


app = _App(
    name="dirl",
    help="Learn control policies from SPECTRL specifications with DiRL (NeurIPS 2021).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)

from dirl_cli.cli import check as _check  # noqa: E402
from dirl_cli.cli import compare as _compare  # noqa: E402
from dirl_cli.cli import envs as _envs  # noqa: E402
from dirl_cli.cli import evaluate as _evaluate  # noqa: E402
from dirl_cli.cli import export as _export  # noqa: E402
from dirl_cli.cli import graph as _graph  # noqa: E402
from dirl_cli.cli import init as _init  # noqa: E402
from dirl_cli.cli import probe as _probe  # noqa: E402
from dirl_cli.cli import report as _report  # noqa: E402
from dirl_cli.cli import show as _show  # noqa: E402
from dirl_cli.cli import store as _store  # noqa: E402
from dirl_cli.cli import sweep as _sweep  # noqa: E402
from dirl_cli.cli import train as _train  # noqa: E402

for _mod in (_graph, _check, _train, _evaluate, _sweep, _compare):
    _mod.register(app)
_export.register(app)
for _mod in (_envs, _init, _probe, _show, _store, _report):
    _mod.register(app)


@app.callback(invoke_without_command=True)
def _root(
    ctx: typer.Context,
    version: bool = typer.Option(
        False, "--version", help="Print the version and exit.", is_eager=True
    ),
) -> None:
    if version:
        import dirl_cli

        typer.echo(f"dirl {dirl_cli.__version__}")
        raise typer.Exit(0)
    if ctx.invoked_subcommand is None:
        typer.echo(ctx.get_help())
        raise typer.Exit(0)


def main() -> None:  # pragma: no cover - `python -m dirl_cli`
    app()
