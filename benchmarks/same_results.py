"""Same seed, same results: train every shipped rooms task and the point-mass example and
compare with the runs recorded before the house refactor (commit ce43193).

    python benchmarks/same_results.py            # check against same_results_ce43193.jsonl
    python benchmarks/same_results.py --record   # print fresh rows (JSON lines) instead

Each row: task, episodes_per_edge, seed 0, the chosen path (null: no path), total env
steps and per edge [successes, estimate episodes, env_steps, train_env_steps,
estimate_env_steps]. The budgets are small (3000 episodes per edge; 10000 where 3000 finds
no path), so the whole check takes about a minute on 2 cores. tests/test_same_results.py
pins four of these rows in the default test run. Since issue 22 (the route-shaped reach
reward, ARS's heading head, unreachable edges left untrained) the rooms rows differ on
purpose, and since issue 21 (edge random streams from the edge's key) every row does; the
test pins the new ones.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RECORDED = Path(__file__).with_name("same_results_ce43193.jsonl")


def run(task_file: str, budget: int) -> dict:
    from dirl_cli.core.errors import TrainingError
    from dirl_cli.lifecycle.train import override, train
    from dirl_cli.run.checkpoint import read_manifest
    from dirl_cli.task.config import load_task

    task = override(load_task(ROOT / task_file), seed=0, episodes_per_edge=budget)
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) / "run"
        try:
            train(task, run_dir)
        except TrainingError:
            pass  # a failed search is a result too
        m = read_manifest(run_dir)
    edges = {
        k: [r.successes, r.episodes, r.env_steps, r.train_env_steps, r.estimate_env_steps]
        for k, r in m.edges.items()
    }
    return {
        "task": task_file,
        "episodes_per_edge": budget,
        "seed": 0,
        "path": m.path,
        "total_env_steps": m.total_env_steps,
        "edges": edges,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--record", action="store_true", help="print fresh rows, compare nothing")
    args = ap.parse_args()
    rows = [json.loads(line) for line in RECORDED.read_text().splitlines() if line.strip()]
    bad = 0
    for want in rows:
        got = run(want["task"], want["episodes_per_edge"])
        if args.record:
            print(json.dumps(got), flush=True)
            continue
        same = got == want
        bad += not same
        print(
            f"{'same' if same else 'DIFFERENT'}  {want['task']} k={want['episodes_per_edge']}: "
            f"path {got['path']}, {got['total_env_steps']:,} env steps",
            flush=True,
        )
    if not args.record:
        print(f"{len(rows) - bad}/{len(rows)} runs match the recorded ones")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
