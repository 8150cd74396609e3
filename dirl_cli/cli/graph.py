"""``dirl graph FILE|RUN``: the abstract graph as a rich view, Graphviz DOT or JSON."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from dirl_cli.cli.common import TrustCode, console, err_console, is_run_dir, read_text, write_output
from dirl_cli.core.errors import DirlError, UsageError


def load_graph_source(path: Path, trust_code: bool = False):
    """(graph, stats or None, chosen path or None, title) from a task, .spectrl file or run.

    A run is checked like every run command checks it (:class:`dirl_cli.run.run.Run`);
    an incomplete one gets a note on stderr saying what it is and what to do."""
    from dirl_cli.graph import build_graph
    from dirl_cli.task.bind import task_graph

    if is_run_dir(path):
        from dirl_cli.core.registry import method, method_entry
        from dirl_cli.run.run import Run
        from dirl_cli.task.bind import bind_task

        run = Run.open(path)
        record = run.record
        task = run.task(trust_code=trust_code)
        bound = bind_task(task, recorded=record.graph)
        try:  # estimates are shown only from a run whose files check out
            run.verify(bound, method(record.method))
        finally:
            bound.close()
        graph = bound.graph  # the run's: DiRL's long edges split into legs (task/legs.py)
        if not record.complete:
            err_console.print(f"note: {path}: {run.state_hint()}")
        if not method_entry(record.method).path and not record.edges:
            err_console.print(
                f"note: {path}: method {record.method} trains no edges of this graph; shown "
                "is the spec's abstract graph, without estimates (its policy: `dirl eval`)",
                markup=False,
                highlight=False,
            )
        stats = {k: r.to_json() for k, r in record.edges.items()}
        return graph, stats, record.path, record.name or path.name
    if path.is_dir():
        raise DirlError(f"{path}: a directory without manifest.json is not a run directory")
    if path.suffix in (".yaml", ".yml"):
        from dirl_cli.task.config import load_task

        task = load_task(path)
        return task_graph(task), None, None, task.name
    from dirl_cli.spec import parse_spec

    return build_graph(parse_spec(read_text(path), path=path)), None, None, path.stem


def rich_view(graph, stats, path) -> None:
    from rich.table import Table

    from dirl_cli.spec.printer import to_text

    vt = Table(title="vertices", show_lines=False)
    vt.add_column("id", justify="right")
    vt.add_column("region (subgoal predicate)")
    vt.add_column("role")
    for v in graph.vertices:
        role = "initial" if v.id == graph.initial else ("final" if v.id in graph.finals else "")
        if v.leg_of:  # DiRL's waypoint on a long edge of the spec (task/legs.py)
            role = "waypoint of u{} -> u{}".format(*v.leg_of.split("-"))
        vt.add_row(
            f"u{v.id}", "S (every state)" if v.id == graph.initial else to_text(v.region), role
        )
    console.print(vt)
    et = Table(title="edges (subtasks)")
    if path:
        et.add_column("path")  # a mark that survives a pipe, where the bold style does not
    et.add_column("edge")
    et.add_column("target")
    et.add_column("safe trajectories")
    if stats is not None:
        et.add_column("p-hat [95% CI]")
    on_path = {f"{a}-{b}" for a, b in zip(path or [], (path or [])[1:], strict=False)}
    for e in graph.edges:
        row = [f"u{e.src} -> u{e.dst}", to_text(graph.target(e)), e.safety.text()]
        if path:
            row.insert(0, "*" if e.key in on_path else "")
        if stats is not None:
            st = stats.get(e.key)
            row.append(
                "not trained"
                if not st
                else f"{st['estimate']:.3f} [{st['ci95'][0]:.3f}, {st['ci95'][1]:.3f}]"
            )
        style = (
            "bold green"
            if e.key in on_path
            else ("dim" if stats is not None and not stats.get(e.key) else None)
        )
        et.add_row(*row, style=style)
    console.print(et)
    console.print(
        f"{len(graph.vertices)} vertices, {len(graph.edges)} edges; finals: "
        + ", ".join(f"u{f}" for f in graph.finals)
    )
    if path:
        console.print("chosen path: " + " -> ".join(f"u{u}" for u in path) + " (edges marked *)")


def register(app: typer.Typer) -> None:
    @app.command("graph")
    def graph_cmd(
        file: Annotated[
            Path,
            typer.Argument(
                help="A task file (.yaml), a .spectrl file, or a run directory.",
                metavar="FILE_OR_RUN_DIR",
            ),
        ],
        dot: Annotated[bool, typer.Option("--dot", help="Print Graphviz DOT.")] = False,
        fmt: Annotated[
            str, typer.Option("--format", help="Output format: `rich`, `dot` or `json`.")
        ] = "rich",
        out: Annotated[
            Path | None, typer.Option("-o", "--output", help="Write to this file.")
        ] = None,
        render: Annotated[
            Path | None,
            typer.Option("--render", help="Render to .svg/.png/.pdf with Graphviz `dot`."),
        ] = None,
        rm: Annotated[
            bool,
            typer.Option("--rm", help="Show the reward machine compiled from the specification."),
        ] = False,
        trust_code: TrustCode = False,
    ) -> None:
        """Show the abstract graph of a specification (or of a trained run, with estimates)."""
        from dirl_cli.graph.dot import to_dot

        if fmt not in ("rich", "dot", "json"):
            raise UsageError(f"--format must be `rich`, `dot` or `json`, got `{fmt}`")
        if dot:
            fmt = "dot"
        if rm:
            from dirl_cli.cli.rm_view import show_machine

            return show_machine(file, fmt, out, render, trust_code)
        graph, stats, path, title = load_graph_source(file, trust_code)
        if render is not None:
            from dirl_cli.graph.render import render_dot

            render_dot(to_dot(graph, name=title, stats=stats, path=path), render)
            return
        if fmt == "dot":
            write_output(to_dot(graph, name=title, stats=stats, path=path), out)
        elif fmt == "json":
            data = graph.to_json()
            if stats is not None:
                data["trained"] = {
                    k: {
                        kk: v[kk]
                        for kk in ("estimate", "ci95", "successes", "episodes", "env_steps")
                    }
                    for k, v in stats.items()
                }
                data["path"] = path
            write_output(json.dumps(data, indent=2) + "\n", out)
        else:
            if out is not None:
                raise UsageError("-o needs --dot or --format json|dot")
            rich_view(graph, stats, path)
