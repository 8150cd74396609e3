"""``dirl check FILE...``: parse, build the graph and resolve every predicate; no training."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from dirl_cli.cli.common import console, err_console, read_text, say_imports
from dirl_cli.core.errors import DirlError, sanitize


def check_file(path: Path) -> list[str]:
    """Problems found in one file (empty when fine); prints a one-line summary when fine."""
    from dirl_cli.graph import build_graph

    if path.suffix in (".yaml", ".yml"):
        from dirl_cli.files.yamlio import load_yaml

        loc = load_yaml(path)
        if isinstance(loc.data, dict) and "kind" in loc.data and "spec" not in loc.data:
            from dirl_cli.envs.registry import check_env, predicate_registry
            from dirl_cli.task.config import env_from_yaml

            env = env_from_yaml(loc)
            say_imports(env, path)
            check_env(env, loc)  # `dirl check` may build the env
            reg = predicate_registry(env)
            console.print(
                sanitize(
                    f"ok {path}: `{env.kind}` environment; predicates: "
                    + ", ".join(d.signature() for d in reg.decls())
                )
            )
            return []
        from dirl_cli.envs.registry import check_env, env_kind, predicate_registry
        from dirl_cli.predicates.bind import check_spec
        from dirl_cli.task.config import load_task

        task = load_task(path, loc)  # parsed once
        say_imports(task.env, task.env_path)
        # what only building the env shows (a kind's check_built), located in its own file
        if env_kind(task.env).check_built is not None:
            check_env(task.env, load_yaml(task.env_path))
        problems = check_spec(
            task.spec,
            predicate_registry(task.env),
            task.env,
            path=task.spec_path,
            source=task.spec_source,
        )
        if problems:
            return [str(p) for p in problems]
        _check_method(task)
        from dirl_cli.task.trial import trial_step

        trial_step(task)  # built, reset and stepped as `dirl train` will
        from dirl_cli.task.regions import empty_regions

        report = empty_regions(task)
        if report is not None and report.found:
            if report.blocks_every_path:
                return [f"{path}: {line}" for line in report.lines()]
            for line in report.lines():
                err_console.print(f"warning: {path}: {line}", markup=False, highlight=False)
        g = build_graph(task.spec)
        console.print(
            sanitize(
                f"ok {path}: env {task.env.name} ({task.env.kind}), {len(g.vertices)} vertices, "
                f"{len(g.edges)} edge{'' if len(g.edges) == 1 else 's'}, algo {task.train.algo}"
            )
        )
        return []
    from dirl_cli.spec import parse_spec

    g = build_graph(parse_spec(read_text(path), path=path))
    edges = f"{len(g.edges)} edge{'' if len(g.edges) == 1 else 's'}"
    console.print(
        sanitize(f"ok {path}: {len(g.vertices)} vertices, {edges} (no environment checked)")
    )
    return []


def _check_method(task) -> None:
    """The method's own check of the task (QRM/CRM/HRM: the machine compiles within its
    budget and the replay sizes fit; R-avi: disjoint regions), as `dirl train` runs it,
    where the env's simulator is installed."""
    from dirl_cli.core.registry import method as get_method
    from dirl_cli.envs.registry import require_extra
    from dirl_cli.task.bind import bind_task

    check = getattr(get_method(task.train.method), "check", None)
    if check is None:
        return
    try:
        require_extra(task.env.kind)
    except DirlError:
        return  # `dirl train` says what to install
    bound = bind_task(task)
    try:
        check(bound)
    finally:
        bound.close()


def register(app: typer.Typer) -> None:
    @app.command("check")
    def check_cmd(
        files: Annotated[
            list[Path],
            typer.Argument(help="Task files, env files or .spectrl files.", metavar="FILE"),
        ],
    ) -> None:
        """Check task, environment and spec files without training."""
        failed = 0
        for f in files:
            try:
                problems = check_file(f)
            except DirlError as e:
                problems = [str(e)]
            for p in problems:
                err_console.print(f"error: {p}", markup=False, highlight=False)
            failed += bool(problems)
        if failed:
            raise typer.Exit(1)
