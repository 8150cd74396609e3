"""``dirl show ENV_OR_TASK``: the world (and a task's regions) before any training."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from dirl_cli.cli.common import console, need_extra
from dirl_cli.core.errors import DirlError


def resolve(target: str):
    """(env definition, task or None, title) for an env name/file, a task file or an example."""
    from dirl_cli.task.catalog import shipped_env, shipped_tasks
    from dirl_cli.task.config import load_env_file, load_task

    path = Path(target)
    if not path.exists():
        if shipped_env(target) is not None:
            path = shipped_env(target)
        elif target.removesuffix(".yaml") in shipped_tasks():
            path = shipped_tasks()[target.removesuffix(".yaml")]
        else:
            from dirl_cli.core.errors import did_you_mean
            from dirl_cli.task.catalog import shipped_envs

            names = [*shipped_envs(), *shipped_tasks()]
            raise DirlError(
                f"{target}: no such file, shipped world or example task{did_you_mean(target, names)}"
            )
    if path.is_dir():
        raise DirlError(f"{path}: is a directory; give an env file, a task file or a world name")
    from dirl_cli.files.yamlio import load_yaml

    loc = load_yaml(path)
    if isinstance(loc.data, dict) and "kind" in loc.data and "spec" not in loc.data:
        env = load_env_file(path)
        return env, None, env.name
    task = load_task(path)
    return task.env, task, f"{task.name} (env {task.env.name})"


def register(app: typer.Typer) -> None:
    @app.command("show")
    def show_cmd(
        target: Annotated[
            str,
            typer.Argument(
                help="A world name (`dirl envs`), an env file, a task file or an example task.",
                metavar="ENV_OR_TASK",
            ),
        ],
        plot: Annotated[
            Path | None,
            typer.Option(
                "--plot", help="Also draw the world to a .png/.svg/.pdf file.", metavar="FILE"
            ),
        ] = None,
    ) -> None:
        """Show a world before training: a map with doors and obstacles, and a task's regions."""
        from dirl_cli.envs.abilities import TextMap, get
        from dirl_cli.envs.registry import predicate_registry

        if plot is not None and plot.suffix.lower() not in (".png", ".svg", ".pdf"):
            raise DirlError(f"{plot}: --plot needs a .png, .svg or .pdf file name")
        env, task, title = resolve(target)
        graph, regions = None, {}
        if task is not None:
            from dirl_cli.graph import build_graph
            from dirl_cli.spec.printer import to_text

            graph = build_graph(task.spec)
            regions = {
                f"u{v.id}": "every state (the start)"
                if v.id == graph.initial
                else to_text(v.region)
                for v in graph.vertices
            }
        console.print(title)
        text_map = get(env, TextMap)
        if text_map is not None:
            console.print(text_map.text_map(task, graph))
            console.print(text_map.legend(task, graph, regions))
        else:
            from dirl_cli.files.dataclass_yaml import to_plain

            console.print(f"`{env.kind}` environment:")
            for k, v in to_plain(env).items():
                if k not in ("kind", "name") and v not in ({}, "", None):
                    console.print(f"  {k}: {v}")
            if regions:
                console.print(
                    "graph vertices:\n" + "\n".join(f"  {k}: {v}" for k, v in regions.items())
                )
        if task is not None:
            from dirl_cli.task.legs import wants_legs

            if wants_legs(task):  # DiRL splits its long edges into legs: say where
                from dirl_cli.graph.legs import describe
                from dirl_cli.task.bind import bind_task

                bound = bind_task(task)
                try:
                    for line in describe(bound.graph):
                        console.print(line)
                finally:
                    bound.close()
        decls = predicate_registry(env).decls()
        console.print("predicates: " + ", ".join(d.signature() for d in decls))
        if plot is not None:
            need_extra("matplotlib", "plot", "--plot")
            from dirl_cli.plots.world import plot_world

            plot_world(env, plot, title, task, graph)
            console.print(f"wrote {plot}")
