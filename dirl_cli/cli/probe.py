"""``dirl probe FILE``: random rollouts of a world (an env file, or a task file's world and
its atoms), before any training: :mod:`dirl_cli.views.probe`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from dirl_cli.cli.common import console, say_imports
from dirl_cli.core.errors import sanitize


def register(app: typer.Typer) -> None:
    @app.command("probe")
    def probe_cmd(
        file: Annotated[
            Path,
            typer.Argument(
                help="An env file, or a task file (its world and its spec's atoms).", metavar="FILE"
            ),
        ],
        episodes: Annotated[
            int, typer.Option("--episodes", min=1, max=10_000, help="Random rollouts.")
        ] = 50,
        steps: Annotated[
            int, typer.Option("--steps", min=1, max=100_000, help="Steps per rollout at most.")
        ] = 200,
        seed: Annotated[
            int, typer.Option("--seed", min=0, help="Seed of the starts and the actions.")
        ] = 0,
    ) -> None:
        """Roll out random actions: how long rollouts last, each coordinate's range, each atom's values, a time scale."""
        from dirl_cli.envs.registry import check_env
        from dirl_cli.files.yamlio import load_yaml
        from dirl_cli.views.probe import probe_world

        loc = load_yaml(file)
        atoms = spec = None
        if isinstance(loc.data, dict) and "kind" in loc.data and "spec" not in loc.data:
            from dirl_cli.task.envfile import env_from_yaml

            env = env_from_yaml(loc)
            say_imports(env, file)
            check_env(env, loc)
        else:
            from dirl_cli.task.bind import bind_task
            from dirl_cli.task.config import load_task

            task = load_task(file, loc)
            env = task.env
            say_imports(env, task.env_path)
            atoms = bind_task(task).fns
            spec = task.spec
        report = probe_world(env, atoms, episodes, steps, seed, spec)
        for line in report.lines():
            console.print(sanitize(line), markup=False, highlight=False)
