"""``dirl envs``: the worlds a task file can name (shipped ones and ./envs/), and example tasks."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from dirl_cli.cli.common import console


def register(app: typer.Typer) -> None:
    @app.command("envs")
    def envs_cmd(
        tasks: Annotated[
            bool, typer.Option("--tasks", help="Also list the example tasks shipped with dirl.")
        ] = False,
    ) -> None:
        """List the worlds (`env: NAME` in a task file) and, with --tasks, the example tasks."""
        from dirl_cli.task.catalog import description, kind, shipped_envs, shipped_tasks

        shipped = shipped_envs()
        local = {p.stem: p for p in sorted(Path("envs").glob("*.yaml"))}
        width = max(len(n) for n in [*shipped, *local, "name"])
        console.print("worlds shipped with dirl (use `env: NAME` in a task file):")
        for name, path in shipped.items():
            own = " (./envs/ has its own copy, used instead)" if name in local else ""
            console.print(f"  {name:<{width}}  {kind(path):<9}  {description(path)}{own}")
        extra = {n: p for n, p in local.items() if n not in shipped}
        if extra:
            console.print("in ./envs/:")
            for name, path in extra.items():
                console.print(f"  {name:<{width}}  {kind(path):<9}  {description(path)}")
        if tasks:
            examples = shipped_tasks()
            w = max(len(n) for n in examples)
            console.print("example tasks (`dirl init FILE --example NAME` copies one to edit):")
            for name, path in examples.items():
                console.print(f"  {name:<{w}}  {description(path)}")
        else:
            console.print("start a task file: dirl init my-task.yaml --env rooms9")
