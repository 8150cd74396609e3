"""Train the paper's three Fetch tasks with TD3 at 1000, 2000 and 4000 episodes per edge
(`dirl sweep`'s engine); report success (1000 eval rollouts), env steps and wall time in a CSV.

    python benchmarks/fetch.py --out benchmarks/out/fetch                  # everything (hours on 2 CPU cores)
    python benchmarks/fetch.py --tasks fetch/pick-and-place --budgets 1000 --seeds 0
    python benchmarks/fetch.py --backend ray --address auto --seeds 0 1 2 3 4   # a Ray cluster

Rows are written to results.csv as jobs finish; rerunning skips finished jobs and resumes
interrupted runs.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import rooms  # noqa: E402  (the shared command line)

TASKS = ["fetch/pick-and-place", "fetch/pick-and-place-static", "fetch/pick-and-place-choice"]
BUDGETS = {"fetch": [1000, 2000, 4000]}


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--seeds" not in argv:
        argv += ["--seeds", "0"]
    return rooms.sweep_main(argv, TASKS, BUDGETS, __doc__, ROOT / "benchmarks" / "out" / "fetch")


if __name__ == "__main__":
    sys.exit(main())
