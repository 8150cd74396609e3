"""``dirl train TASK``: run the task's method, with live progress and a resumable run directory."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Annotated

import typer

from dirl_cli.cli.common import (
    NoStore,
    StoreDir,
    TensorBoardDir,
    TrustCode,
    console,
    edge_store,
    err_console,
    need_extra,
    say_imports,
)
from dirl_cli.core.errors import UsageError
from dirl_cli.core.limits import MAX_EPISODES, MAX_PROCESSES, MAX_SEED
from dirl_cli.core.registry import METHODS, method_entry

_METHOD_HELP = (
    f"Override train.method: {', '.join(METHODS)} (the task file's train.<method> "
    "settings, else the method's defaults)."
)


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
        tensorboard: TensorBoardDir = None,
    ) -> None:
        """Learn a policy for a task with its method (train.method, default dirl) and save it in a run directory."""
        import signal

        from dirl_cli.cli.progress import TrainProgress

        def _on_term(signum, frame):  # a kill saves like Ctrl-C does
            raise KeyboardInterrupt

        signal.signal(signal.SIGTERM, _on_term)
        progress = TrainProgress(quiet)
        if tensorboard is not None:
            need_extra("tensorboard", "tensorboard", "--tensorboard")
        if resume is not None:
            given = (task_file, seed, episodes_per_edge, out, method)
            if any(x is not None for x in given):
                raise UsageError(
                    "--resume takes the run directory alone: the task, seed, budget and method are the run's own"
                )
            run_dir = resume
            start = _resume_run(resume, progress, workers, store, no_store, trust_code, tensorboard)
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
            run_dir, start = _new_run(
                task_file, seed, episodes_per_edge, method, out, progress, workers, store, no_store,
                tensorboard,
            )  # fmt: skip
        t0 = time.perf_counter()
        try:
            manifest = start()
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
        console.print(
            f"done: {_result_words(manifest, run_dir)}; {wall:.1f} s", markup=False, highlight=False
        )
        console.print(
            f"run saved in {run_dir}; next: dirl eval {run_dir}", markup=False, highlight=False
        )


def _with_tensorboard(cb, logdir: Path | None, run_dir: Path):
    """The progress callback, and a TensorBoard writer into ``logdir/<run name>`` when
    ``--tensorboard`` was given."""
    if logdir is None:
        return cb
    from dirl_cli.run.callbacks import CallbackList, TensorBoardWriter

    return CallbackList([cb, TensorBoardWriter(Path(logdir) / Path(run_dir).resolve().name)])


def _resume_run(
    run_dir: Path, progress, workers: int, store, no_store: bool, trust_code: bool, tensorboard
):
    """What finishes the interrupted run ``run_dir``: a call that returns its record."""
    from dirl_cli.lifecycle.train import train
    from dirl_cli.run.run import Run

    run_method = Run.open(run_dir).record.method
    progress.graph_note = method_entry(run_method).graph_note
    _note_unused_workers(workers, run_method)
    edges = edge_store(store, no_store, run_method)
    return lambda: train(
        run_dir=run_dir,
        resume=True,
        callback=_with_tensorboard(progress, tensorboard, run_dir),
        trust_code=trust_code,
        workers=workers,
        store=edges,
    )


def _new_run(
    task_file, seed, episodes_per_edge, method, out, progress, workers, store, no_store, tensorboard
):
    """(run directory, a call that trains the task into it and returns its record), once the
    task file is read and checked (its extra installed, its subgoals reachable)."""
    from dirl_cli.envs.registry import require_extra
    from dirl_cli.lifecycle.train import default_run_dir, override, train
    from dirl_cli.task.config import load_task

    task = override(
        load_task(task_file), seed=seed, episodes_per_edge=episodes_per_edge, method=method
    )
    require_extra(task.env.kind)  # before a run directory is made
    say_imports(task.env, task.env_path)
    if task.time_scale:  # the world's time scale set steps_per_edge
        err_console.print(f"note: {task.time_scale}", markup=False, highlight=False)
    _check_regions(task)
    progress.graph_note = method_entry(task.train.method).graph_note
    _note_unused_workers(workers, task.train.method)
    if method is not None:
        _note_unused_algo(task)
    edges = edge_store(store, no_store, task.train.method)
    run_dir = out or default_run_dir(task)
    return run_dir, lambda: train(
        task,
        run_dir,
        callback=_with_tensorboard(progress, tensorboard, run_dir),
        workers=workers,
        store=edges,
    )


def _result_words(manifest, run_dir: Path) -> str:
    """The run's result (its path and bound, or its last curve point) and its env steps."""
    from dirl_cli.core.stats import bound_words

    path = " -> ".join(f"u{u}" for u in manifest.path or [])
    counts = [
        (manifest.edges[k].successes, manifest.edges[k].episodes) for k in manifest.path_edges or []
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
    return f"{what}; {steps}"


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


def _note_unused_algo(task) -> None:
    """One line when ``--method`` picks a method that does not learn with the task file's
    ``train.algo`` (a file that names both is refused; a file that names no method serves
    several, so the algo is kept and unused)."""
    from dirl_cli.task.config import unused_algo

    allowed = unused_algo(task.train, task.env.kind)
    if allowed is None:
        return
    err_console.print(
        f"note: `train.algo: {task.train.algo}` of {task.path.name} is not used: --method "
        f"{task.train.method} learns with {' or '.join(allowed)} (its settings: "
        f"`train.{task.train.method}`)",
        markup=False,
        highlight=False,
    )


def _check_regions(task) -> None:
    """Warn about subgoals no state satisfies; refuse a task that cannot succeed for them."""
    from dirl_cli.core.errors import TrainingError
    from dirl_cli.task.regions import empty_regions

    report = empty_regions(task)
    if report is None or not report.found:
        return
    if report.blocks_every_path:
        raise TrainingError("\n".join(f"{task.path}: {line}" for line in report.lines()))
    for line in report.lines(edges=False):
        err_console.print(f"warning: {task.path}: {line}", markup=False, highlight=False)


def _last_curve_point(run_dir) -> str:
    from dirl_cli.run.run import Run

    row = Run(run_dir).last_curve_row()
    try:
        return f"last curve point: success {row['success']:.3f} on {row['episodes']} rollouts"
    except (KeyError, TypeError, ValueError):  # no point, or one without these numbers
        return "no learning-curve point"
