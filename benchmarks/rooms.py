"""Train every rooms task of the paper over its budgets and seeds with `dirl sweep`'s engine;
write results.csv, the learning curves and the sample-complexity plots.

    python benchmarks/rooms.py --out benchmarks/out/rooms            # everything (long)
    python benchmarks/rooms.py --tasks rooms9/phi5 --seeds 0 1 --budgets 30000
    python benchmarks/rooms.py --backend ray --address auto          # on a Ray cluster

Each job is one `dirl train` of one task at one budget (episodes per edge) and seed, then
an evaluation on 1000 fresh rollouts judged by the spec's monitor (dirl_cli.sweep). A
rerun into the same --out skips finished jobs and resumes interrupted ones.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

PAPER_BUDGETS = {
    "rooms9": [3000, 6000, 12000, 18000, 24000, 30000],
    "rooms16-open": [6000, 12000, 24000, 48000, 60000, 72000],
    "rooms16-blocked": [6000, 12000, 24000, 48000, 60000, 72000],
}
TASKS = [f"{env}/phi{i}" for env in PAPER_BUDGETS for i in range(1, 6)]


def sweep_main(argv, tasks: list[str], budgets: dict[str, list[int]], doc: str, out: Path) -> int:
    """The shared command line of the benchmark scripts: plan per world, run, summarise."""
    from dirl_cli.core.errors import DirlError
    from dirl_cli.sweep import make_backend, plan_jobs, run_sweep, summary_markdown

    ap = argparse.ArgumentParser(
        description=doc, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--out", type=Path, default=out)
    ap.add_argument("--tasks", nargs="*", default=tasks, help="e.g. rooms9/phi5")
    ap.add_argument("--seeds", nargs="*", type=int, default=[0, 1, 2, 3, 4])
    ap.add_argument(
        "--budgets",
        nargs="*",
        type=int,
        default=None,
        help="episodes per edge (default: the paper's k values for each world)",
    )
    ap.add_argument(
        "--backend",
        choices=["ray", "process", "serial"],
        default=None,
        help="default: ray if installed, else process",
    )
    ap.add_argument("--address", default=None, help="a Ray cluster to join")
    ap.add_argument("--jobs", type=int, default=None, help="jobs at once (default: CPU count)")
    ap.add_argument("--no-plots", action="store_true", help="write the CSV only")
    args = ap.parse_args(argv)
    try:
        jobs = []
        for t in args.tasks:
            world = t.split("/")[0]
            jobs += plan_jobs(
                [ROOT / "specs" / f"{t}.yaml"],
                args.seeds,
                args.out,
                budgets=args.budgets or budgets.get(world),
                eval_episodes=1000,
            )
        backend = make_backend(args.backend, args.jobs, args.address)
        print(f"{len(jobs)} jobs on {backend.name}, {backend.slots} at once", flush=True)

        def on_job(job, row, prog):
            print(
                f"[{prog.done}/{prog.total} done, {prog.running} running, {prog.failed} failed] "
                f"{job.id}: {row['status']} success={row['success'] or 0:.3f} "
                f"steps={int(row['env_steps']):,} train={float(row['train_wall_s']):.1f}s",
                flush=True,
            )

        res = run_sweep(jobs, args.out, backend, on_job=on_job, plots=not args.no_plots)
    except DirlError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(summary_markdown(res.rows))
    return 0


def main(argv=None) -> int:
    return sweep_main(argv, TASKS, PAPER_BUDGETS, __doc__, ROOT / "benchmarks" / "out" / "rooms")


if __name__ == "__main__":
    sys.exit(main())
