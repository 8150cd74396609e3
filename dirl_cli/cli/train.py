"""``dirl train TASK``: run the task's method, with live progress and a resumable run directory."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path
from typing import Annotated, Any

import typer

from dirl_cli.cli.common import (
    NoStore,
    StoreDir,
    TrustCode,
    console,
    edge_store,
    err_console,
    say_imports,
)
from dirl_cli.errors import UsageError, sanitize
from dirl_cli.limits import MAX_EPISODES, MAX_PROCESSES, MAX_SEED
from dirl_cli.registry import METHODS, method_entry

_METHOD_HELP = (
    f"Override train.method: {', '.join(METHODS)} (the task file's train.<method> "
    "settings, else the method's defaults)."
)


def _one_line(text: str) -> str:
    """Text from a record (a stop reason) as one terminal-safe line."""
    return sanitize(str(text)).replace("\n", " ").replace("\r", " ")[:300]


class _Progress:
    """Rich display on a terminal; plain lines otherwise; nothing with --quiet."""

    def __init__(self, quiet: bool):
        from dirl_cli.callbacks import TrainCallback

        self.graph_note = ""  # what the run's method says about the graph (its registry entry)
        self.curve_rows = 0
        self.judging = False  # the final policy's judged rollouts have begun
        self.quiet = quiet
        self.tty = console.is_terminal
        self.bar = None
        self.task_id = None
        self.graph = None
        self.last_line = 0.0
        self.t0 = time.perf_counter()
        self.trained = 0  # edges trained (or loaded from the run or the edge store) so far
        self.from_store = 0  # of those, edges read from the edge store
        self.steps = 0  # env steps of those edges
        self.seen: dict[str, int] = {}  # edge key -> env steps counted (a retry adds the rest)
        base = self

        class CB(TrainCallback):
            def on_start(self, run_dir, graph, resumed):
                base.graph = graph
                base.t0 = time.perf_counter()
                base.say(f"run directory: {run_dir}")
                base.say(
                    f"graph: {len(graph.vertices)} vertices, {len(graph.edges)} edges"
                    + (f" ({base.graph_note})" if base.graph_note else "")
                    + (f"; resuming with {resumed} edges already trained" if resumed else "")
                )

            def on_checkpoint(self, manifest):
                if manifest.status == "complete" and not base.judging:
                    base.judging = True  # the final rollouts, judged by the spec's monitor
                    base.stop_bar()
                    base.say(
                        f"judging the final policy on {manifest.config.get('eval', {}).get('episodes', '')} "
                        "fresh rollouts (eval.episodes) by the spec's monitor ..."
                    )

            def on_curve(self, row):
                if "iteration" not in row and base.judging:
                    lo, hi = row["ci95"]
                    wins = round(row["success"] * row["episodes"])
                    base.say(
                        f"judged: success {row['success']:.3f} [95% CI {lo:.3f}, {hi:.3f}] "
                        f"({wins}/{row['episodes']} rollouts"
                        + (f", horizon {row['horizon']}" if "horizon" in row else "")
                        + f"); {time.perf_counter() - base.t0:.1f} s elapsed"
                    )
                base.curve_rows += 1
                if "iteration" in row and base.curve_rows % 10 == 0:  # SPECTRL, TLTL
                    base.say(
                        f"iteration {row['iteration']}: success {row['success']:.3f} on "
                        f"{row['episodes']} fresh rollouts; {row['env_steps']:,} env steps"
                    )

            def on_vertex(self, u, cost, queue):
                prob = math.exp(-cost) if math.isfinite(cost) else 0.0
                base.say(
                    f"vertex u{u} popped: path estimate {prob:.3f}; queue: "
                    + (", ".join(f"u{q}" for q in queue) or "empty")
                )

            def on_edge_start(self, edge, budget, cached):
                if cached:
                    return
                base.start_bar(edge, budget)

            def on_iteration(self, edge, info):
                base.update_bar(edge, info)

            def on_edge_end(self, edge, rec):
                from dirl_cli.algos.base import StopRule

                base.stop_bar()
                base.trained += edge.key not in base.seen
                base.from_store += edge.key not in base.seen and bool(rec.reused_env_steps)
                before = base.seen.get(edge.key, 0)  # a retry's record counts the attempts before
                grown = int(rec.env_steps) >= before
                base.steps += int(rec.env_steps) - before if grown else int(rec.env_steps)
                base.seen[edge.key] = int(rec.env_steps)
                lo, hi = rec.ci95
                cost = (
                    f"reused from the edge store (record {rec.store_key[:12]}): "
                    f"{rec.reused_env_steps:,} env steps saved"
                    if rec.reused_env_steps and not rec.retries
                    else f"{rec.env_steps:,} env steps, {rec.wall_s:.1f} s"
                )
                base.say(
                    f"edge u{edge.src} -> u{edge.dst} [{rec.target}]: p = {rec.estimate:.3f} "
                    f"[{lo:.3f}, {hi:.3f}] ({rec.successes}/{rec.episodes}), "
                    f"{cost}; " + base.overall()
                )
                for r in rec.retries:
                    n, why = r["attempt"] + 1, _one_line(r["stop"])
                    base.say(f"  attempt {n}: {why}; retried with a fresh seed")
                if rec.stop and (rec.retries or StopRule.of_record(rec) is not StopRule.PASSED_CHECK):
                    whose = " (the record's)" if rec.reused_env_steps and not rec.retries else ""
                    base.say(f"  learner{whose}: {_one_line(rec.stop)}")

            def on_finish(self, manifest):
                base.stop_bar()

        self.cb = CB()

    def overall(self, steps: int = 0) -> str:
        """Progress of the whole run: edges trained of those in the graph, steps, elapsed."""
        known = len(self.graph.edges) if self.graph is not None else 0
        reused = f" ({self.from_store} from the edge store)" if self.from_store else ""
        return (
            f"run: {self.trained}/{known} edges trained{reused}, {self.steps + steps:,} env "
            f"steps, {time.perf_counter() - self.t0:.1f} s elapsed"
        )

    def say(self, text: str) -> None:
        if self.quiet:
            return
        text = sanitize(text)  # a stop reason or target read from a record or a store
        if self.bar is not None:
            self.bar.console.print(text, markup=False, highlight=False)
        else:
            console.print(text, markup=False, highlight=False)

    def start_bar(self, edge, budget) -> None:
        if edge.key in self.seen:  # a DiRL retry (the edge's end says why) or an R-avi round
            self.say(f"training edge u{edge.src} -> u{edge.dst} again (budget {budget:,} episodes)")
        if self.quiet or not self.tty:
            if edge.key not in self.seen:
                self.say(f"training edge u{edge.src} -> u{edge.dst} (budget {budget:,} episodes)")
            return
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        self.bar = Progress(
            TextColumn("[bold]edge {task.fields[edge]}"),
            BarColumn(),
            TextColumn("{task.fields[info]}"),
            TimeElapsedColumn(),
            console=console,
            transient=True,
        )
        self.bar.start()
        self.task_id = self.bar.add_task(
            "edge", total=1.0, edge=f"u{edge.src}->u{edge.dst}", info=""
        )

    def update_bar(self, edge, info: dict[str, Any]) -> None:
        total = info.get("iterations") or info.get("episodes_total")
        done = info.get("iteration") or info.get("episodes")
        succ = info.get("success_rate")
        text = f"{info.get('env_steps', 0):,} steps" + (
            f", rollout success {succ:.2f}" if succ is not None else ""
        )
        if self.bar is not None and total:
            known = len(self.graph.edges) if self.graph is not None else 0
            text += (
                f" | run: {self.trained}/{known} edges, "
                f"{self.steps + info.get('env_steps', 0):,} steps"
            )
            self.bar.update(self.task_id, completed=min(1.0, done / total), info=text)
        elif not self.quiet and not self.tty and time.monotonic() - self.last_line > 10:
            self.last_line = time.monotonic()
            self.say(f"  ... {done}/{total} iterations, {text}")

    def stop_bar(self) -> None:
        if self.bar is not None:
            self.bar.stop()
            self.bar = None


def register(app: typer.Typer) -> None:
    @app.command("train")
    def train_cmd(
        task_file: Annotated[
            Path | None, typer.Argument(help="Task file (YAML).", show_default=False)
        ] = None,
        out: Annotated[
            Path | None, typer.Option("--out", help="Run directory (default runs/<task>-<time>/).")
        ] = None,
        seed: Annotated[
            int | None, typer.Option("--seed", max=MAX_SEED, help="Override the task's seed.")
        ] = None,
        episodes_per_edge: Annotated[
            int | None,
            typer.Option(
                "--episodes-per-edge", max=MAX_EPISODES, help="Override train.episodes_per_edge."
            ),
        ] = None,
        resume: Annotated[
            Path | None, typer.Option("--resume", help="Finish an interrupted run directory.")
        ] = None,
        method: Annotated[
            str | None,
            typer.Option("--method", help=_METHOD_HELP),
        ] = None,
        workers: Annotated[
            int,
            typer.Option(
                "--workers",
                max=MAX_PROCESSES,
                help="Processes training at once (the edges out of a popped vertex); "
                "the result is the same for every N.",
            ),
        ] = 1,
        quiet: Annotated[
            bool, typer.Option("--quiet", "-q", help="Print only the result.")
        ] = False,
        store: StoreDir = None,
        no_store: NoStore = False,
        trust_code: TrustCode = False,
    ) -> None:
        """Learn a policy for a task with its method (train.method, default dirl) and save it in a run directory."""
        import signal

        from dirl_cli.config import load_task
        from dirl_cli.train import override, train

        def _on_term(signum, frame):  # a kill saves like Ctrl-C does
            raise KeyboardInterrupt

        signal.signal(signal.SIGTERM, _on_term)
        progress = _Progress(quiet)
        if resume is not None:
            if (
                task_file is not None
                or seed is not None
                or episodes_per_edge is not None
                or out is not None
                or method is not None
            ):
                raise UsageError(
                    "--resume takes the run directory alone: the task, seed, budget and method are the run's own"
                )
            run_dir = resume
            from dirl_cli import checkpoint as ck

            run_method = ck.read_manifest(run_dir).method
            progress.graph_note = method_entry(run_method).graph_note
            _note_unused_workers(workers, run_method)
            edges = edge_store(store, no_store, run_method)
            t0 = time.perf_counter()
            try:
                manifest = train(
                    run_dir=run_dir,
                    resume=True,
                    callback=progress.cb,
                    trust_code=trust_code,
                    workers=workers,
                    store=edges,
                )
            except KeyboardInterrupt:
                progress.stop_bar()
                err_console.print(
                    f"interrupted; what was saved is kept. Resume with: dirl train --resume {run_dir}"
                )
                sys.exit(130)
        else:
            if task_file is None:
                raise UsageError(
                    "give a task file (e.g. `dirl train specs/rooms9/phi5.yaml`) or --resume RUN_DIR"
                )
            if trust_code:
                raise UsageError(
                    "--trust-code is for --resume RUN_DIR: your own task file's env is "
                    "imported without it"
                )
            task = override(
                load_task(task_file), seed=seed, episodes_per_edge=episodes_per_edge, method=method
            )
            from dirl_cli.envs.registry import require_extra

            require_extra(task.env.kind)  # before a run directory is made
            say_imports(task.env, task.env_path)
            if task.time_scale:  # the world's time scale set steps_per_edge
                err_console.print(f"note: {task.time_scale}", markup=False, highlight=False)
            _check_regions(task)
            from dirl_cli.train import default_run_dir

            progress.graph_note = method_entry(task.train.method).graph_note
            _note_unused_workers(workers, task.train.method)
            edges = edge_store(store, no_store, task.train.method)
            run_dir = out or default_run_dir(task)
            t0 = time.perf_counter()
            try:
                manifest = train(task, run_dir, callback=progress.cb, workers=workers, store=edges)
            except KeyboardInterrupt:
                progress.stop_bar()
                err_console.print(
                    f"interrupted; what was saved is kept. Resume with: dirl train --resume {run_dir}"
                )
                sys.exit(130)
        wall = time.perf_counter() - t0
        if resume is not None and progress.graph is None:  # nothing was left to train
            console.print(
                f"{run_dir} is complete already: its files check out and nothing was changed",
                markup=False,
                highlight=False,
            )
        from dirl_cli.stats import bound_words

        path = " -> ".join(f"u{u}" for u in manifest.path or [])
        counts = [
            (manifest.edges[k].successes, manifest.edges[k].episodes)
            for k in manifest.path_edges or []
        ]
        if manifest.path_edges or method_entry(manifest.method).path:
            what = f"path {path}; {bound_words(counts)}"
        else:  # a method without a path: its last learning-curve point
            what = f"{manifest.method}; " + _last_curve_point(run_dir)
        steps = f"{manifest.total_env_steps:,} env steps"
        reused = [r for r in manifest.edges.values() if r.reused_env_steps]
        if reused and manifest.trained_env_steps is not None:
            saved = sum(r.reused_env_steps for r in reused)
            steps += (
                f" ({manifest.trained_env_steps:,} trained by this run; {len(reused)} "
                f"edge{'' if len(reused) == 1 else 's'} reused from the edge store saved {saved:,})"
            )
        console.print(f"done: {what}; {steps}; {wall:.1f} s", markup=False, highlight=False)
        console.print(
            f"run saved in {run_dir}; next: dirl eval {run_dir}", markup=False, highlight=False
        )


def _note_unused_workers(workers: int, method: str) -> None:
    """One line when ``--workers N`` (N > 1) goes to a method that trains one policy at a
    time: the run is the same as with ``--workers 1``."""
    if workers > 1 and not METHODS[method].parallel_edges:
        err_console.print(
            f"note: --workers is not used: method {method} trains one policy at a time "
            "(only dirl trains sibling edges in worker processes)",
            markup=False,
            highlight=False,
        )


def _check_regions(task) -> None:
    """Warn about subgoals no state satisfies; refuse a task that cannot succeed for them."""
    from dirl_cli.errors import TrainingError
    from dirl_cli.regions import empty_regions

    report = empty_regions(task)
    if report is None or not report.empty:
        return
    if report.blocks_every_path:
        raise TrainingError(f"{task.path}: " + "; ".join(report.lines()))
    for line in report.lines():
        err_console.print(f"warning: {task.path}: {line}", markup=False, highlight=False)


def _last_curve_point(run_dir) -> str:
    import json

    from dirl_cli import layout
    from dirl_cli.errors import CheckpointError

    try:
        curve = layout.run_path(Path(run_dir), layout.CURVE)
        lines = curve.read_text(encoding="utf-8").splitlines()
        row = json.loads(lines[-1])
        return f"last curve point: success {row['success']:.3f} on {row['episodes']} rollouts"
    except (OSError, ValueError, IndexError, KeyError, TypeError, CheckpointError):
        return "no learning-curve point"
