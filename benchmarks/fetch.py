"""Train the paper's three Fetch tasks with TD3 at 1000, 2000 and 4000 episodes per edge;
report success (1000 eval rollouts), env steps and wall time in a CSV.

    python benchmarks/fetch.py --out benchmarks/out/fetch                  # everything (hours on 2 CPU cores)
    python benchmarks/fetch.py --tasks fetch/pick-and-place --budgets 1000 --seeds 0

Jobs run on a local process pool (one per core, one torch thread each) and are appended to
results.csv as they finish; rerunning skips finished jobs and resumes interrupted runs.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import rooms  # noqa: E402  (shares the job runner and CSV layout)

TASKS = ["fetch/pick-and-place", "fetch/pick-and-place-static", "fetch/pick-and-place-choice"]
BUDGETS = [1000, 2000, 4000]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "out" / "fetch")
    ap.add_argument("--tasks", nargs="*", default=TASKS)
    ap.add_argument("--budgets", nargs="*", type=int, default=BUDGETS)
    ap.add_argument("--seeds", nargs="*", type=int, default=[0])
    ap.add_argument("--dispatch", default="process", choices=["serial", "process"])
    ap.add_argument("--workers", type=int, default=None)
    args = ap.parse_args(argv)
    forwarded = [
        "--out",
        str(args.out),
        "--tasks",
        *args.tasks,
        "--seeds",
        *map(str, args.seeds),
        "--budgets",
        *map(str, args.budgets),
        "--dispatch",
        args.dispatch,
        "--no-plots",
    ]
    if args.workers:
        forwarded += ["--workers", str(args.workers)]
    return rooms.main(forwarded)


if __name__ == "__main__":
    sys.exit(main())
