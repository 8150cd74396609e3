"""``dirl compare TASK... --methods dirl,spectrl,tltl --seeds 0-4 [--budget STEPS] --out DIR``.

A thin caller of the sweep engine (:mod:`dirl_cli.sweep`): the grid method x seed x task
(DiRL once per ``--dirl-budgets`` k), run on its backends, resumable (finished runs are
skipped), then ``OUT/curves.csv`` (every run's curve points and final evaluation,
:mod:`dirl_cli.sweep.compare`) and ``OUT/compare-<env>.png``. ``--plot`` redraws the
plots from an existing ``curves.csv`` without running anything.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import typer

from dirl_cli.cli.common import add_store_options, console, err_console, int_list, need_extra
from dirl_cli.errors import DirlError, UsageError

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


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):
        raise UsageError(f"{message} (see `dirl compare --help`)")


def parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="dirl compare", description=USAGE, formatter_class=argparse.RawTextHelpFormatter
    )
    p.add_argument("tasks", nargs="*", type=Path, metavar="TASK", help="task files (YAML)")
    p.add_argument("--methods", default="dirl,spectrl,tltl", help="comma-separated methods")
    p.add_argument("--seeds", default="0", help="seeds: 0-4 or 0,1,2 (default 0)")
    p.add_argument(
        "--budget", help="env steps per run of the baselines: N, auto:F or TASK=..., (see above)"
    )
    p.add_argument("--dirl-budgets", help="DiRL's episodes per edge k, comma-separated")
    p.add_argument("--out", type=Path, required=True, help="comparison directory")
    p.add_argument("--backend", choices=["ray", "process", "serial"], help="where runs go")
    p.add_argument("--jobs", type=int, help="runs at once (default: CPU count)")
    p.add_argument("--eval-episodes", type=int, help="final eval rollouts (default: the task's)")
    p.add_argument("--plot", action="store_true", help="only redraw the plots from OUT/curves.csv")
    p.add_argument(
        "--xmax",
        type=float,
        help="with --plot: end every panel's x axis at this many env steps (a close-up, "
        "written as compare-<env>-to-<xmax>.png beside the full plots)",
    )
    add_store_options(p)
    p.add_argument("--quiet", "-q", action="store_true", help="print only the summary")
    return p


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


def _grid(args) -> tuple[list[str], list[int], list[int] | None]:
    """(methods, seeds, DiRL's k values or None) of the command line, each without repeats."""
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    if not methods:
        raise UsageError("--methods names no method")
    if len(set(methods)) != len(methods):
        raise UsageError("--methods repeats a method")
    seeds = int_list(args.seeds, "--seeds")
    dirl_k = int_list(args.dirl_budgets, "--dirl-budgets") if args.dirl_budgets else None
    if dirl_k is not None and 0 in dirl_k:
        raise UsageError("--dirl-budgets must be at least 1")
    if dirl_k is not None and len(set(dirl_k)) != len(dirl_k):
        raise UsageError("--dirl-budgets repeats a value")
    return methods, seeds, dirl_k


def main(argv: list[str]) -> None:

    args = parser().parse_args(argv)
    if args.plot:
        _redraw(args.out, args.xmax)
        return
    if args.xmax is not None:
        raise UsageError("--xmax only goes with --plot (redraw OUT's plots as a close-up)")
    if not args.tasks:
        raise UsageError("give at least one task file (or --plot to redraw from OUT/curves.csv)")
    methods, seeds, dirl_k = _grid(args)
    from dirl_cli.registry import BUDGET_REFERENCE, METHODS
    from dirl_cli.sweep.compare import Budget

    def per_edge(m: str) -> bool:  # a method with DiRL's budget: episodes per edge, k
        return m in METHODS and METHODS[m].budget == "episodes_per_edge"

    budget = Budget(args.budget) if args.budget is not None else None
    for t in args.tasks:
        if not t.is_file():
            raise DirlError(f"{t}: no such task file")
    from dirl_cli.sweep import plan_jobs
    from dirl_cli.sweep.jobs import task_label

    labels = [task_label(t) for t in args.tasks]
    if budget is not None:
        budget.check_tasks(labels)
    from dirl_cli.cli.common import edge_store, note_unused_store

    store = edge_store(args.store, args.no_store)

    def plan(ms: list[str], steps) -> list:
        jobs = []
        for m in ms:
            jobs += plan_jobs(
                args.tasks,
                seeds,
                args.out,
                methods=[m],
                budgets=dirl_k if per_edge(m) else None,
                eval_episodes=args.eval_episodes,
                env_steps=steps,
                store=store.root if store is not None else None,
            )
        return jobs

    def say(text: str) -> None:
        if not args.quiet:
            console.print(text, markup=False, highlight=False, soft_wrap=True)

    # every job checked before any starts (an auto:F budget is known after DiRL's runs,
    # within --budget's own bound)
    known = {k: v for k, v in budget.resolve(labels, [], auto=False).items()} if budget else None
    note_unused_store(args.store, plan(methods, known))
    old_results, old_curves = _old_tables(args.out)
    if budget is not None and budget.needs_dirl:  # DiRL first: auto:F needs its steps
        first = plan([m for m in methods if m == BUDGET_REFERENCE], None)
        rows = _sweep(first, args, old_results, old_curves, say) if first else old_curves
        rest = [m for m in methods if m != BUDGET_REFERENCE]
        steps = budget.resolve(labels, rows)
        say("budgets: " + ", ".join(f"{k} {v:,}" for k, v in steps.items()))
        if rest:
            _sweep(plan(rest, steps), args, *_old_tables(args.out), say)
        return
    steps = budget.resolve(labels, []) if budget is not None else None
    _sweep(plan(methods, steps), args, old_results, old_curves, say)


def _old_tables(out: Path) -> tuple[list[dict], list[dict]]:
    """OUT/results.csv and OUT/curves.csv as they are (empty where absent)."""
    from dirl_cli.sweep import RESULTS
    from dirl_cli.sweep.compare import CURVES, read_curves
    from dirl_cli.sweep.results import read_csv

    results = read_csv(out / RESULTS) if (out / RESULTS).is_file() else []
    curves = read_curves(out / CURVES) if (out / CURVES).is_file() else []
    return results, curves


def _sweep(jobs: list, args, old_results: list[dict], old_curves: list[dict], say) -> list[dict]:
    """Run ``jobs`` into OUT, keeping the other runs' rows of its tables; returns the new
    curve table."""
    from dirl_cli.sweep import run_sweep
    from dirl_cli.sweep.backends import make_backend
    from dirl_cli.sweep.compare import (
        CURVES,
        curve_rows,
        merge_rows,
        write_compare_plots,
        write_curves,
    )
    from dirl_cli.sweep.jobs import is_finished

    backend = make_backend(args.backend, args.jobs)
    mine = {j.run_dir for j in jobs}
    keep = [r for r in old_results if r.get("run_dir") not in mine]
    skipped = sum(1 for j in jobs if is_finished(j))
    say(
        f"compare: {len(jobs)} runs into {args.out} ({skipped} finished already: reused); "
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

    res = run_sweep(jobs, args.out, backend, on_job=on_job, plots=False, keep=keep)
    rows = merge_rows(old_curves, curve_rows(res.rows))
    write_curves(args.out / CURVES, rows)
    from dirl_cli.extras import plots_skipped

    note = plots_skipped() if rows else None
    if note:
        err_console.print(f"note: {note}", markup=False, highlight=False)
    plots = []
    if rows and note is None:
        try:
            plots = write_compare_plots(rows, args.out)
        except DirlError as e:  # the table is written; the plots are what cannot be drawn
            console.print(f"note: no plots: {e}", markup=False, highlight=False, soft_wrap=True)
    ok = sum(r["status"] == "ok" for r in res.rows)
    refused = sum(r["status"] == "refused" for r in res.rows)  # a method that cannot run a task
    console.print(
        f"done: {ok} ok, {refused} refused, {len(res.failed) - refused} not ok, "
        f"{res.skipped} reused of {len(res.rows)}; "
        f"{len(rows)} curve rows in {args.out / CURVES}"
        + (f"; plots: {', '.join(p.name for p in plots)}" if plots else ""),
        markup=False,
        highlight=False,
        soft_wrap=True,
    )
    from dirl_cli.cli.sweep import raise_if_crashed

    raise_if_crashed(res.rows, res.csv)
    return rows


def register(app: typer.Typer) -> None:
    @app.command(
        "compare",
        context_settings={
            "ignore_unknown_options": True,
            "allow_extra_args": True,
            "help_option_names": [],
        },
        add_help_option=False,
    )
    def compare_cmd(ctx: typer.Context) -> None:
        """Compare methods (DiRL, SPECTRL, TLTL, ...) on the same tasks: learning curves
        over seeds in one CSV and Figure-3-style plots (see `dirl compare --help`)."""
        import sys

        argv = list(ctx.args)
        if "-h" in argv or "--help" in argv:
            parser().print_help(sys.stdout)
            return
        main(argv)
