"""``dirl compare TASK... --methods dirl,spectrl,tltl --seeds 0-4 [--budget STEPS] --out DIR``.

A thin caller of the sweep engine (:mod:`dirl_cli.sweep`): the grid method x seed x task
(DiRL once per ``--dirl-budgets`` k), run on its backends, resumable (finished runs are
skipped), then ``OUT/curves.csv`` (every run's curve points and final evaluation,
:mod:`dirl_cli.sweep.compare`) and ``OUT/compare-<env>.png``. ``--plot`` redraws the
plots from an existing ``curves.csv`` without running anything.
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
    need_extra,
)
from dirl_cli.cli.helptext import prose
from dirl_cli.core.errors import DirlError, UsageError

USAGE = """Compare methods on the same tasks: train and evaluate every method x seed x task (each
a run directory under OUT/runs/, finished ones skipped), then write OUT/curves.csv (one row
per curve point of every run, and one per final evaluation) and OUT/compare-<env>.png
(success against env steps, mean and band over seeds, one panel per task). Rows already in
OUT's tables from other runs (other methods, earlier sweeps) are kept. DiRL runs once per k
of --dirl-budgets (default: each task's own train.episodes_per_edge).

--budget caps the env steps of every method that takes a budget (spectrl, tltl, qrm, crm,
hrm, ravi, ravi-plus; not dirl), per task if you like: comma-separated entries, VALUE for every task
or TASK=VALUE for one (TASK: rooms9/phi1, or phi1 for every task of that name). VALUE is
env steps (5000000 or 5e6) or auto:F, F times DiRL's mean env steps at its largest k for
that task, measured in OUT (DiRL's runs, this sweep's or earlier ones, go first). E.g.
  --budget auto:3                      3x DiRL's largest budget, on every task
  --budget 2e6,phi5=auto:3             2 M env steps, but 3x DiRL's on phi5
Under a budget, qrm/crm/hrm log a curve point every 1/15 of it, and ravi runs rounds
until the budget (stopping inside the round that reaches it) instead of its
outer_iterations. No method counts more than its budget."""


METHODS_DEFAULT = "dirl,spectrl,tltl"

SHORT = (
    "Compare methods (DiRL, SPECTRL, TLTL, ...) on the same tasks: learning curves over seeds "
    "in one CSV and Figure-3-style plots (see `dirl compare --help`)."
)


def _redraw(out: Path, xmax: float | None) -> None:
    import math

    if xmax is not None and not (math.isfinite(xmax) and xmax > 0):
        raise UsageError(f"--xmax must be a positive number of env steps, got {xmax:g}")
    from dirl_cli.sweep.compare import CURVES, read_curves, write_compare_plots

    need_extra("matplotlib", "plot", "--plot")
    rows = read_curves(out / CURVES)
    if not rows:
        raise DirlError(f"{out / CURVES}: the curve table has no rows")
    need_extra("matplotlib", "plot", "--plot")
    plots = write_compare_plots(rows, out, xmax=xmax)
    console.print("wrote " + ", ".join(str(p) for p in plots), markup=False, highlight=False)


def _grid(
    methods_text: str, seeds_text: str, dirl_budgets: str | None
) -> tuple[list[str], list[int], list[int] | None]:
    """(methods, seeds, DiRL's k values or None) of the command line, each without repeats."""
    methods = [m.strip() for m in methods_text.split(",") if m.strip()]
    if not methods:
        raise UsageError("--methods names no method")
    if len(set(methods)) != len(methods):
        raise UsageError("--methods repeats a method")
    seeds = int_list(seeds_text, "--seeds")
    dirl_k = int_list(dirl_budgets, "--dirl-budgets") if dirl_budgets else None
    if dirl_k is not None and 0 in dirl_k:
        raise UsageError("--dirl-budgets must be at least 1")
    if dirl_k is not None and len(set(dirl_k)) != len(dirl_k):
        raise UsageError("--dirl-budgets repeats a value")
    return methods, seeds, dirl_k


def main(
    tasks: list[Path],
    out: Path,
    *,
    methods: str = METHODS_DEFAULT,
    seeds: str = "0",
    budget: str | None = None,
    dirl_budgets: str | None = None,
    backend: str | None = None,
    jobs: int | None = None,
    eval_episodes: int | None = None,
    plot: bool = False,
    xmax: float | None = None,
    store: Path | None = None,
    no_store: bool = False,
    tensorboard: Path | None = None,
    quiet: bool = False,
) -> None:
    """Run the comparison (or, with ``plot``, only redraw its plots) as the command line says."""
    if plot:
        _redraw(out, xmax)
        return
    _check_tasks(tasks, xmax)
    method_list, seed_list, dirl_k = _grid(methods, seeds, dirl_budgets)
    from dirl_cli.core.registry import BUDGET_REFERENCE, METHODS
    from dirl_cli.sweep.compare import Budget

    def per_edge(m: str) -> bool:  # a method with DiRL's budget: episodes per edge, k
        return m in METHODS and METHODS[m].budget == "episodes_per_edge"

    limit = Budget(budget) if budget is not None else None
    from dirl_cli.sweep import plan_jobs
    from dirl_cli.sweep.backends import make_backend
    from dirl_cli.sweep.jobs import task_label

    labels = [task_label(t) for t in tasks]
    if limit is not None:
        limit.check_tasks(labels)
    from dirl_cli.cli.common import edge_store, need_extra, note_unused_store

    if tensorboard is not None:
        need_extra("tensorboard", "tensorboard", "--tensorboard")

    edges = edge_store(store, no_store)

    def plan(ms: list[str], steps) -> list:
        planned = []
        for m in ms:
            planned += plan_jobs(
                tasks,
                seed_list,
                out,
                methods=[m],
                budgets=dirl_k if per_edge(m) else None,
                eval_episodes=eval_episodes,
                env_steps=steps,
                store=edges.root if edges is not None else None,
                tensorboard=tensorboard,
            )
        return planned

    def runs():  # the backend, made for each round of runs
        return make_backend(backend, jobs)

    def say(text: str) -> None:
        if not quiet:
            console.print(text, markup=False, highlight=False, soft_wrap=True)

    # every job checked before any starts (an auto:F budget is known after DiRL's runs,
    # within --budget's own bound)
    known = {k: v for k, v in limit.resolve(labels, [], auto=False).items()} if limit else None
    note_unused_store(store, plan(method_list, known))
    old_results, old_curves = _old_tables(out)
    if limit is not None and limit.needs_dirl:  # DiRL first: auto:F needs its steps
        first = plan([m for m in method_list if m == BUDGET_REFERENCE], None)
        rows = _sweep(first, out, runs, old_results, old_curves, say) if first else old_curves
        rest = [m for m in method_list if m != BUDGET_REFERENCE]
        steps = limit.resolve(labels, rows)
        say("budgets: " + ", ".join(f"{k} {v:,}" for k, v in steps.items()))
        if rest:
            _sweep(plan(rest, steps), out, runs, *_old_tables(out), say)
        return
    steps = limit.resolve(labels, []) if limit is not None else None
    _sweep(plan(method_list, steps), out, runs, old_results, old_curves, say)


def _check_tasks(tasks: list[Path], xmax: float | None) -> None:
    """A comparison's task files exist, and --xmax comes only with --plot."""
    if xmax is not None:
        raise UsageError("--xmax only goes with --plot (redraw OUT's plots as a close-up)")
    if not tasks:
        raise UsageError("give at least one task file (or --plot to redraw from OUT/curves.csv)")
    for t in tasks:
        if not t.is_file():
            raise DirlError(f"{t}: no such task file")


def _old_tables(out: Path) -> tuple[list[dict], list[dict]]:
    """OUT/results.csv and OUT/curves.csv as they are (empty where absent)."""
    from dirl_cli.sweep import RESULTS
    from dirl_cli.sweep.compare import CURVES, read_curves
    from dirl_cli.sweep.results import read_csv

    results = read_csv(out / RESULTS) if (out / RESULTS).is_file() else []
    curves = read_curves(out / CURVES) if (out / CURVES).is_file() else []
    return results, curves


def _sweep(
    jobs: list, out: Path, runs, old_results: list[dict], old_curves: list[dict], say
) -> list[dict]:
    """Run ``jobs`` into ``out`` on the backend ``runs()`` makes, keeping the other runs' rows
    of its tables; returns the new curve table."""
    from dirl_cli.sweep import run_sweep
    from dirl_cli.sweep.compare import (
        CURVES,
        curve_rows,
        merge_rows,
        write_compare_plots,
        write_curves,
    )
    from dirl_cli.sweep.jobs import is_finished

    backend = runs()
    mine = {j.run_dir for j in jobs}
    keep = [r for r in old_results if r.get("run_dir") not in mine]
    skipped = sum(1 for j in jobs if is_finished(j))
    say(
        f"compare: {len(jobs)} runs into {out} ({skipped} finished already: reused); "
        f"{len(keep)} rows of other runs kept; backend {backend.name}, {backend.slots} at once"
    )
    t0 = time.perf_counter()

    def on_job(job, row, prog):
        succ = f"success {float(row['success']):.3f}" if row["status"] == "ok" else row["error"]
        say(
            f"[{prog.done}/{prog.total}] {job.id}: {row['status']}; {succ}; "
            f"{int(row['env_steps']):,} env steps; {float(row['wall']):.1f} s  "
            f"[{time.perf_counter() - t0:.0f} s]"
        )

    res = run_sweep(jobs, out, backend, on_job=on_job, plots=False, keep=keep)
    rows = merge_rows(old_curves, curve_rows(res.rows))
    write_curves(out / CURVES, rows)
    from dirl_cli.core.extras import plots_skipped

    note = plots_skipped() if rows else None
    if note:
        err_console.print(f"note: {note}", markup=False, highlight=False)
    plots = []
    if rows and note is None:
        try:
            plots = write_compare_plots(rows, out)
        except DirlError as e:  # the table is written; the plots are what cannot be drawn
            console.print(f"note: no plots: {e}", markup=False, highlight=False, soft_wrap=True)
    ok = sum(r["status"] == "ok" for r in res.rows)
    refused = sum(r["status"] == "refused" for r in res.rows)  # a method that cannot run a task
    console.print(
        f"done: {ok} ok, {refused} refused, {len(res.failed) - refused} not ok, "
        f"{res.skipped} reused of {len(res.rows)}; "
        f"{len(rows)} curve rows in {out / CURVES}"
        + (f"; plots: {', '.join(p.name for p in plots)}" if plots else ""),
        markup=False,
        highlight=False,
        soft_wrap=True,
    )
    from dirl_cli.cli.sweep import raise_if_crashed

    raise_if_crashed(res.rows, res.csv)
    return rows


def register(app: typer.Typer) -> None:
    @app.command("compare", help=prose(USAGE), short_help=SHORT)
    def compare_cmd(
        out: Annotated[
            Path, typer.Option("--out", help="Comparison directory.", show_default=False)
        ],
        tasks: GridTasks = None,
        methods: Annotated[
            str,
            typer.Option("--methods", metavar="M,...", help="Comma-separated methods."),
        ] = METHODS_DEFAULT,
        seeds: Annotated[
            str,
            typer.Option(
                "--seeds", metavar="S", help="Seeds: 0-4 or 0,1,2 (default 0).", show_default=False
            ),
        ] = "0",
        budget: Annotated[
            str | None,
            typer.Option(
                "--budget",
                metavar="B",
                help="Env steps per run of the baselines: N, auto:F or TASK=..., (see above).",
                show_default=False,
            ),
        ] = None,
        dirl_budgets: Annotated[
            str | None,
            typer.Option(
                "--dirl-budgets",
                metavar="K,...",
                help="DiRL's episodes per edge k, comma-separated.",
                show_default=False,
            ),
        ] = None,
        backend: GridBackend = None,
        jobs: GridJobs = None,
        eval_episodes: GridEvalEpisodes = None,
        plot: Annotated[
            bool, typer.Option("--plot", help="Only redraw the plots from OUT/curves.csv.")
        ] = False,
        xmax: Annotated[
            float | None,
            typer.Option(
                "--xmax",
                help="With --plot: end every panel's x axis at this many env steps (a close-up, "
                "written as compare-<env>-to-<xmax>.png beside the full plots).",
                show_default=False,
            ),
        ] = None,
        store: GridStoreDir = None,
        no_store: NoStore = False,
        tensorboard: TensorBoardDir = None,
        quiet: GridQuiet = False,
    ) -> None:
        main(
            tasks or [],
            out,
            methods=methods,
            seeds=seeds,
            budget=budget,
            dirl_budgets=dirl_budgets,
            backend=backend,
            jobs=jobs,
            eval_episodes=eval_episodes,
            plot=plot,
            xmax=xmax,
            store=store,
            no_store=no_store,
            tensorboard=tensorboard,
            quiet=quiet,
        )
