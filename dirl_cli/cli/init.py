"""``dirl init FILE``: write a starter task file to edit."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from dirl_cli.cli.common import console


def register(app: typer.Typer) -> None:
    @app.command("init")
    def init_cmd(
        file: Annotated[
            Path,
            typer.Argument(
                help="The task file to write (.yaml is added if missing).", metavar="FILE"
            ),
        ],
        env: Annotated[
            str,
            typer.Option(
                "--env",
                help="A world shipped with dirl (`dirl envs`), or your own env file (a .yaml path).",
                metavar="NAME|FILE",
            ),
        ] = "rooms9",
        example: Annotated[
            str | None,
            typer.Option(
                "--example",
                help="Copy an example task's spec (`dirl envs --tasks`), e.g. rooms9/phi5.",
                metavar="NAME",
            ),
        ] = None,
        force: Annotated[bool, typer.Option("--force", help="Overwrite an existing file.")] = False,
    ) -> None:
        """Write a starter task file: a world, a spec to edit, and the defaults as comments."""
        from dirl_cli.task.starter import write_starter

        path = write_starter(file, env, example, force)
        console.print(f"wrote {path}; next: dirl show {path}, then dirl train {path}")
