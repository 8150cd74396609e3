"""Where a DiRL run's env steps go, per edge: training rollouts, early-stop checks, estimate.

    nice -n 10 python benchmarks/rooms_steps.py dirl_cli/data/specs/rooms9/phi5.yaml --seeds 0-4
    nice -n 10 python benchmarks/rooms_steps.py shipped --seeds 0-4 --totals

Trains each task at each seed (no edge store) and prints, per trained edge: its iterations,
the steps of its ARS training rollouts (iterations x 2 directions rollouts of at most the
horizon each), of its early-stop checks (how many, how many rollouts), of its estimate,
and the rule that stopped it; then per task the mean of each part over the seeds, the mean
total and each seed's success (the run's judged curve row: 1000 rollouts, eval seed 0, as
``dirl eval``). ``--totals`` prints only the per-task lines. The three parts add up to the
run's ``total_env_steps`` (checked: a mismatch is printed). ``--set KEY=VALUE`` changes a
learner setting (``--set directions=12``) or a train one (``--set train.episodes_per_edge=3000``)
for an experiment.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


CHECK_STEPS: dict[str, int] = {}
"""Edge key -> env steps of its early-stop checks, counted by :func:`count_checks`."""


def count_checks() -> None:
    """Count the steps of ARS's checks: its module's ``roll_out`` (the checks' only use of
    it) wrapped, so the same script measures code that does not log them."""
    from dirl_cli.algos import ars

    inner = ars.roll_out

    def counted(task, *a, **k):
        wins, tried, steps = inner(task, *a, **k)
        CHECK_STEPS[task.name] = CHECK_STEPS.get(task.name, 0) + int(steps)
        return wins, tried, steps

    ars.roll_out = counted


def edge_parts(run_dir: Path, key: str, rec) -> dict:
    """Training, check and estimate steps of one edge record, from its log rows."""
    rows = [json.loads(x) for x in (run_dir / rec.log).read_text().splitlines() if x]
    checks = [r for r in rows if "check_episodes" in r]
    check_steps = CHECK_STEPS.get(key, 0)
    return {
        "iterations": len(rows),
        "train": rec.train_env_steps - check_steps,
        "checks": len(checks),
        "check_rollouts": sum(int(r["check_episodes"]) for r in checks),
        "check": check_steps,
        "estimate": rec.estimate_env_steps,
        "stop": rec.stop,
    }


def with_settings(task, settings: list[str]):
    """``task`` with ``KEY=VALUE`` settings of its learner (``top=8``) or of ``train``
    (``train.estimate_episodes=500``); values are Python literals."""
    import ast
    import dataclasses

    for kv in settings:
        key, _, text = kv.partition("=")
        value = ast.literal_eval(text)
        if key.startswith("train."):
            train = dataclasses.replace(task.train, **{key[6:]: value})
            task = dataclasses.replace(task, train=train)
        else:
            task = dataclasses.replace(
                task, learner=dataclasses.replace(task.learner, **{key: value})
            )
    return task


def run(task_file: Path, seed: int, settings: list[str] = ()) -> dict:
    from dirl_cli.core.errors import TrainingError
    from dirl_cli.lifecycle.train import override, train
    from dirl_cli.run.checkpoint import read_manifest
    from dirl_cli.task.config import load_task

    task = with_settings(override(load_task(task_file), seed=seed), settings)
    CHECK_STEPS.clear()
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) / "run"
        try:
            train(task, run_dir)
        except TrainingError:
            pass
        m = read_manifest(run_dir)
        curve = (run_dir / "curve.jsonl").read_text().splitlines() if m.complete else []
        success = json.loads(curve[-1])["success"] if curve else None
        edges = {k: edge_parts(run_dir, k, r) for k, r in m.edges.items()}
    total = sum(e["train"] + e["check"] + e["estimate"] for e in edges.values())
    return {"task": task_file.stem, "world": task_file.parent.name, "seed": seed,
            "total": m.total_env_steps, "success": success, "parts_sum": total, "edges": edges}  # fmt: skip


def main() -> int:
    from dirl_cli.cli.common import int_list

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("tasks", nargs="+", help="task files, or `shipped`")
    ap.add_argument("--seeds", default="0-4", type=lambda s: int_list(s, "--seeds"))
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a learner setting (top=8) or train.KEY=VALUE, for experiments",
    )
    ap.add_argument("--totals", action="store_true", help="only the per-task sums")
    args = ap.parse_args()
    count_checks()
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from rooms_reach import task_files

    files = task_files(args.tasks)
    print("| task | seed | edge | iterations | training | checks (rollouts) | check steps "
          "| estimate | stop |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    for f in files:
        sums = {"train": 0, "check": 0, "estimate": 0, "total": 0}
        success = []
        for s in args.seeds:
            r = run(f, s, args.set)
            if r["total"] != r["parts_sum"]:
                print(f"mismatch: {f} seed {s}: total {r['total']} != parts {r['parts_sum']}")
            for k, e in r["edges"].items():
                for p in ("train", "check", "estimate"):
                    sums[p] += e[p]
                if not args.totals:
                    print(f"| {r['world']}/{r['task']} | {s} | {k} | {e['iterations']} | "
                          f"{e['train']:,} | {e['checks']} ({e['check_rollouts']}) | "
                          f"{e['check']:,} | {e['estimate']:,} | {e['stop']} |")  # fmt: skip
            sums["total"] += r["total"]
            success.append("failed" if r["success"] is None else f"{r['success']:.3f}")
            sys.stdout.flush()
        n = len(args.seeds)
        print(f"| {f.parent.name}/{f.stem} | mean of {n} | all | | {sums['train'] / n:,.0f} | | "
              f"{sums['check'] / n:,.0f} | {sums['estimate'] / n:,.0f} | total "
              f"{sums['total'] / n:,.0f}; success {' '.join(success)} |")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
