"""``dirl sweep TASK... --seeds S... [--budgets K...] [--methods M...] --out DIR``.

``--seeds``, ``--budgets`` and ``--methods`` take lists after them, spaces, commas and
(numbers) ranges alike (``--seeds 0 1 2``, ``--seeds 0-2``, ``--methods dirl,qrm``); every
mistake is a one-line ``error:`` and exit code 1.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from dirl_cli.cli.common import (
    GridBackend,
    GridEvalEpisodes,
    GridJobs,
    GridQuiet,
    GridStoreDir,
    GridTasks,
    NoStore,
    TensorBoardDir,
    console,
    err_console,
    int_list,
    spaced_lists,
)
from dirl_cli.cli.helptext import prose
from dirl_cli.core.errors import DirlError, UsageError

USAGE = """Train and evaluate a grid of runs (task x method x budget x seed), each a normal run
directory under OUT/runs/; write OUT/results.csv (one tidy row per job) and the benchmark
plots. Rerunning into the same OUT skips finished jobs and resumes interrupted ones.

Backends: ray (a local Ray, or the cluster at --address; pip install 'dirl[ray]'), process
(a local process pool) or serial. Default: ray if it is installed, else process."""

SHORT = (
    "Train and evaluate a grid of runs (tasks x methods x budgets x seeds) on Ray or local "
    "processes; one results CSV and plots (see `dirl sweep --help`)."
)

LISTS = ("--seeds", "--budgets", "--methods")
"""The options that take a list after them (``--seeds 0 1 2``)."""


def grid_lists(
    seeds: str, budgets: str | None, methods: str | None
) -> tuple[list[int], list[int] | None, list[str] | None]:
    """(seeds, budgets or None, methods or None) of the comma-joined option values; each
    takes commas and (numbers) ranges, so `--seeds 0-4 --methods dirl,qrm` as dirl compare
    takes them works here too."""
    seed_list = int_list(seeds, "--seeds")
    budget_list = int_list(budgets, "--budgets") if budgets is not None else None
    if budget_list and any(b < 1 for b in budget_list):
        raise UsageError("--budgets must be at least 1")
    method_list = None
    if methods is not None:
        method_list = [m.strip() for m in methods.split(",") if m.strip()]
        if not method_list:
            raise UsageError("--methods names no method")
    return seed_list, budget_list, method_list


def _on_term(signum, frame):  # a kill stops the sweep like Ctrl-C: runs saved, workers ended
    raise KeyboardInterrupt


def main(
    tasks: list[Path],
    seeds: list[int],
    out: Path,
    *,
    budgets: list[int] | None = None,
    methods: list[str] | None = None,
    backend: str | None = None,
    address: str | None = None,
    jobs: int | None = None,
    workers: int = 1,
    eval_episodes: int | None = None,
    plots: bool = True,
    store: Path | None = None,
    no_store: bool = False,
    tensorboard: Path | None = None,
    quiet: bool = False,
) -> None:
    """Plan the grid, run it on the backend, print each job's line and the summary."""
    import signal

    from dirl_cli.sweep import plan_jobs, run_sweep
    from dirl_cli.sweep.backends import make_backend, ray_available
    from dirl_cli.sweep.jobs import is_finished

    if workers < 1:
        raise UsageError("--workers must be at least 1")
    for t in tasks:
        if not t.is_file():
            raise DirlError(f"{t}: no such task file")
    from dirl_cli.cli.common import edge_store, need_extra, note_unused_store

    if tensorboard is not None:
        need_extra("tensorboard", "tensorboard", "--tensorboard")

    edges = edge_store(store, no_store)
    grid = plan_jobs(
        tasks,
        seeds,
        out,
        budgets=budgets,
        methods=methods,
        eval_episodes=eval_episodes,
        workers=workers,
        store=edges.root if edges is not None else None,
        tensorboard=tensorboard,
    )
    note_unused_store(store, grid)
    chosen = backend or ("ray" if ray_available() else "process")
    runner = make_backend(chosen, jobs, address, workers)
    where = f" ({runner.where})" if chosen == "ray" else ""
    if backend is None:
        where += " (default: ray is installed)" if chosen == "ray" else " (default: no ray)"

    def say(text: str) -> None:
        if not quiet:
            console.print(text, markup=False, highlight=False, soft_wrap=True)

    n = len(grid)
    say(
        f"sweep: {n} job{'' if n == 1 else 's'} into {out}; "
        f"backend {chosen}{where}, {runner.slots} at once"
    )
    t0 = time.perf_counter()
    signal.signal(signal.SIGTERM, _on_term)

    def on_job(job, row, prog):
        succ = f"success {float(row['success']):.3f}" if row["status"] == "ok" else row["error"]
        say(
            f"[{prog.done}/{prog.total} done, {prog.running} running, {prog.failed} failed] "
            f"{job.id}: {row['status']}; {succ}; {int(row['env_steps']):,} env steps; "
            f"{float(row['wall']):.1f} s  [{time.perf_counter() - t0:.0f} s]"
        )

    skipped = sum(1 for j in grid if is_finished(j))
    if skipped:
        say(f"{skipped} of {len(grid)} jobs already finished: skipped")
    res = run_sweep(grid, out, runner, on_job=on_job, plots=plots)
    if res.note:
        err_console.print(f"note: {res.note}", markup=False, highlight=False)
    ok = sum(r["status"] == "ok" for r in res.rows)
    console.print(
        f"done: {ok} ok, {len(res.failed)} not ok, {res.skipped} skipped of {len(res.rows)}; "
        f"results in {res.csv}"
        + (f"; plots: {', '.join(p.name for p in res.plots)}" if res.plots else ""),
        markup=False,
        highlight=False,
        soft_wrap=True,
    )
    raise_if_crashed(res.rows, res.csv)


def raise_if_crashed(rows: list[dict], table: Path) -> None:
    """Exit 1 when a job crashed (a no-path search or a refusal is a result; a crash is not)."""
    from dirl_cli.sweep.jobs import FINISHED

    bad = [r for r in rows if r["status"] not in FINISHED and r["status"] != "pending"]
    if bad:
        raise DirlError(
            f"{len(bad)} of {len(rows)} jobs did not finish ({bad[0]['task']} {bad[0]['method']} "
            f"seed {bad[0]['seed']}: {bad[0]['status']}; the error column of {table} says why); "
            "rerun the same command to retry them"
        )


def register(app: typer.Typer) -> None:
    @app.command("sweep", cls=spaced_lists(*LISTS), help=prose(USAGE), short_help=SHORT)
    def sweep_cmd(
        tasks: GridTasks,
        seeds: Annotated[
            str,
            typer.Option(
                "--seeds",
                metavar="S...",
                help="Seeds: 0 1 2, or 0-4 and 0,2 as dirl compare takes them.",
                show_default=False,
            ),
        ],
        out: Annotated[Path, typer.Option("--out", help="Sweep directory.", show_default=False)],
        budgets: Annotated[
            str | None,
            typer.Option(
                "--budgets",
                metavar="K...",
                help="Episodes per edge: 3000 10000 or 3000,10000 (default: each task's own).",
                show_default=False,
            ),
        ] = None,
        methods: Annotated[
            str | None,
            typer.Option(
                "--methods",
                metavar="M...",
                help="Methods: dirl qrm or dirl,qrm (default: each task's train.method).",
                show_default=False,
            ),
        ] = None,
        backend: GridBackend = None,
        address: Annotated[
            str | None,
            typer.Option(
                "--address",
                help="Join the Ray cluster at this address (--backend ray).",
                show_default=False,
            ),
        ] = None,
        jobs: GridJobs = None,
        workers: Annotated[
            int,
            typer.Option(
                "--workers",
                help="Processes per job (dirl train --workers).",
                show_default=False,
            ),
        ] = 1,
        eval_episodes: GridEvalEpisodes = None,
        no_plots: Annotated[bool, typer.Option("--no-plots", help="Write the CSV only.")] = False,
        store: GridStoreDir = None,
        no_store: NoStore = False,
        tensorboard: TensorBoardDir = None,
        quiet: GridQuiet = False,
    ) -> None:
        seed_list, budget_list, method_list = grid_lists(seeds, budgets, methods)
        main(
            tasks,
            seed_list,
            out,
            budgets=budget_list,
            methods=method_list,
            backend=backend,
            address=address,
            jobs=jobs,
            workers=workers,
            eval_episodes=eval_episodes,
            plots=not no_plots,
            store=store,
            no_store=no_store,
            tensorboard=tensorboard,
            quiet=quiet,
        )
