"""``dirl sweep TASK... --seeds S... [--budgets K...] [--methods M...] --out DIR``.

Lists after an option (``--seeds 0 1``) are not something click parses, so this command
hands its arguments to :mod:`argparse` (its ``--help`` is argparse's); every mistake is
still a one-line ``error:`` and exit code 1.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import typer

from dirl_cli.cli.common import add_store_options, console, err_console, int_list
from dirl_cli.errors import DirlError, UsageError

USAGE = """Train and evaluate a grid of runs (task x method x budget x seed), each a normal run
directory under OUT/runs/; write OUT/results.csv (one tidy row per job) and the benchmark
plots. Rerunning into the same OUT skips finished jobs and resumes interrupted ones.

Backends: ray (a local Ray, or the cluster at --address; pip install 'dirl[ray]'), process
(a local process pool) or serial. Default: ray if it is installed, else process."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):
        raise UsageError(f"{message} (see `dirl sweep --help`)")


def parser() -> argparse.ArgumentParser:
    p = _Parser(prog="dirl sweep", description=USAGE, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("tasks", nargs="+", type=Path, metavar="TASK", help="task files (YAML)")
    p.add_argument(
        "--seeds",
        nargs="+",
        required=True,
        help="seeds: 0 1 2, or 0-4 and 0,2 as dirl compare takes them",
    )
    p.add_argument(
        "--budgets",
        nargs="+",
        help="episodes per edge: 3000 10000 or 3000,10000 (default: each task's own)",
    )
    p.add_argument(
        "--methods",
        nargs="+",
        help="methods: dirl qrm or dirl,qrm (default: each task's train.method)",
    )
    p.add_argument("--out", type=Path, required=True, help="sweep directory")
    p.add_argument("--backend", choices=["ray", "process", "serial"], help="where jobs run")
    p.add_argument("--address", help="join the Ray cluster at this address (--backend ray)")
    p.add_argument("--jobs", type=int, help="jobs at once on this machine (default: CPU count)")
    p.add_argument(
        "--workers", type=int, default=1, help="processes per job (dirl train --workers)"
    )
    p.add_argument(
        "--eval-episodes", type=int, help="eval rollouts (default: the task's eval.episodes)"
    )
    p.add_argument("--no-plots", action="store_true", help="write the CSV only")
    add_store_options(p)
    p.add_argument("--quiet", "-q", action="store_true", help="print only the summary")
    return p


def parse_args(argv: list[str]) -> argparse.Namespace:
    """The arguments, with --seeds, --budgets and --methods as lists: each takes spaces,
    commas and (numbers) ranges alike, so `--seeds 0-4 --methods dirl,qrm` as dirl
    compare takes them works here too."""
    args = parser().parse_args(argv)
    args.seeds = [s for tok in args.seeds for s in int_list(tok, "--seeds")]
    if args.budgets:
        args.budgets = [b for tok in args.budgets for b in int_list(tok, "--budgets")]
        if any(b < 1 for b in args.budgets):
            raise UsageError("--budgets must be at least 1")
    if args.methods is not None:
        args.methods = [m.strip() for tok in args.methods for m in tok.split(",") if m.strip()]
        if not args.methods:
            raise UsageError("--methods names no method")
    return args


def _on_term(signum, frame):  # a kill stops the sweep like Ctrl-C: runs saved, workers ended
    raise KeyboardInterrupt


def main(argv: list[str]) -> None:
    import signal

    from dirl_cli.sweep import plan_jobs, run_sweep
    from dirl_cli.sweep.backends import make_backend, ray_available
    from dirl_cli.sweep.jobs import is_finished

    args = parse_args(argv)
    if args.workers < 1:
        raise UsageError("--workers must be at least 1")
    for t in args.tasks:
        if not t.is_file():
            raise DirlError(f"{t}: no such task file")
    from dirl_cli.cli.common import edge_store, note_unused_store

    store = edge_store(args.store, args.no_store)
    jobs = plan_jobs(
        args.tasks,
        args.seeds,
        args.out,
        budgets=args.budgets,
        methods=args.methods,
        eval_episodes=args.eval_episodes,
        workers=args.workers,
        store=store.root if store is not None else None,
    )
    note_unused_store(args.store, jobs)
    chosen = args.backend or ("ray" if ray_available() else "process")
    backend = make_backend(chosen, args.jobs, args.address, args.workers)
    where = f" ({backend.where})" if chosen == "ray" else ""
    if args.backend is None:
        where += " (default: ray is installed)" if chosen == "ray" else " (default: no ray)"

    def say(text: str) -> None:
        if not args.quiet:
            console.print(text, markup=False, highlight=False, soft_wrap=True)

    n = len(jobs)
    say(
        f"sweep: {n} job{'' if n == 1 else 's'} into {args.out}; "
        f"backend {chosen}{where}, {backend.slots} at once"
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

    skipped = sum(1 for j in jobs if is_finished(j))
    if skipped:
        say(f"{skipped} of {len(jobs)} jobs already finished: skipped")
    res = run_sweep(jobs, args.out, backend, on_job=on_job, plots=not args.no_plots)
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
    @app.command(
        "sweep",
        context_settings={
            "ignore_unknown_options": True,
            "allow_extra_args": True,
            "help_option_names": [],
        },
        add_help_option=False,
    )
    def sweep_cmd(ctx: typer.Context) -> None:
        """Train and evaluate a grid of runs (tasks x methods x budgets x seeds) on Ray or
        local processes; one results CSV and plots (see `dirl sweep --help`)."""
        import sys

        argv = list(ctx.args)
        if "-h" in argv or "--help" in argv:
            parser().print_help(sys.stdout)
            return
        main(argv)
