"""Train SPECTRL or TLTL on a task file and evaluate it; a driver until the method
registry lands (``dirl train --method``).

    python -m dirl_cli.methods.baselines specs/rooms9/phi2.yaml --method spectrl --seed 0

Episodes have H = m d + c steps (m = 20, c = 30, d the longest path of the task's
abstract graph; BASELINES.md section 0). Iterations and SPECTRL's C default to the
reference's values for the paper's rooms tasks (the file's env and name), else 1000 and
10. The learning curve (env steps so far, success on fresh rollouts) goes to
``OUT/curve.jsonl``, the final evaluation to ``OUT/summary.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from dirl_cli.bind import bind_task
from dirl_cli.config import load_task
from dirl_cli.errors import DirlError
from dirl_cli.graph.abstract import AbstractGraph
from dirl_cli.methods import spectrl, tltl
from dirl_cli.methods.rollout_ars import judge, learn_rollouts, run_policy
from dirl_cli.stats import wilson_interval

METHODS = ("spectrl", "tltl")
# (env, task file stem) -> (ARS iterations, SPECTRL's C), BASELINES.md section 1
PAPER: dict[tuple[str, str], tuple[int, float]] = {
    **{
        ("rooms9", f"phi{i + 1}"): (it, c)
        for i, (it, c) in enumerate(
            zip((1000, 1000, 1500, 1000, 1000), (10, 10, 9, 9, 9), strict=True)
        )
    },
    **{
        ("rooms16-open", f"phi{i + 1}"): (it, 9.0)
        for i, it in enumerate((1500, 1000, 1500, 1500, 1000))
    },
}


def longest_path(graph: AbstractGraph) -> int:
    """d: the most edges on a path from the initial vertex to a final one."""
    depth = {graph.initial: 0}
    for v in graph.vertices:  # ids are topological
        for e in graph.outgoing(v.id):
            if v.id in depth:
                depth[e.dst] = max(depth.get(e.dst, 0), depth[v.id] + 1)
    return max(depth.get(f, 0) for f in graph.finals)


def baseline_horizon(graph: AbstractGraph, m: int = 20, c: int = 30) -> int:
    """H = m d + c."""
    return m * longest_path(graph) + c


def train_baseline(
    task_path: str | Path,
    method: str,
    seed: int = 0,
    iterations: int | None = None,
    out: str | Path | None = None,
    final_episodes: int = 1000,
    log=print,
    train_fns: dict | None = None,
) -> dict[str, Any]:
    """Train ``method`` on the task file, evaluate on ``final_episodes`` fresh rollouts (at H
    and at the task's eval horizon) and return the summary (also written under ``out``).

    ``train_fns`` replaces the atoms' quantitative functions in the training reward only
    (an ablation: success is always judged with the task's own predicates)."""
    if method not in METHODS:
        raise DirlError(f"unknown method `{method}`; choose from {', '.join(METHODS)}")
    task = load_task(task_path)
    bound = bind_task(task)
    horizon = baseline_horizon(bound.graph)
    ref_iters, C = PAPER.get((task.env.name, Path(task_path).stem), (1000, 10.0))
    fns = bound.fns if train_fns is None else train_fns
    if method == "spectrl":
        problem: Any = spectrl.SpectrlTask(task.spec, fns, bound.sim, horizon, bound=C)
        cfg = spectrl.default_config()
    else:
        problem = tltl.TltlTask(task.spec, fns, bound.sim, horizon)
        cfg = tltl.default_config()
    cfg = replace(cfg, iterations=iterations or ref_iters)
    rng = np.random.default_rng([seed, 11])
    out_dir = Path(out) if out is not None else None
    curve_file = None
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        curve_file = (out_dir / "curve.jsonl").open("w")
    t0 = time.perf_counter()

    def on_row(row: dict[str, Any]) -> None:
        if "eval_success" in row:
            point = {
                "iteration": row["iteration"],
                "env_steps": row["env_steps"],
                "success": row["eval_success"],
                "mean_return": row["eval_return"],
                "wall_s": round(time.perf_counter() - t0, 2),
            }
            if curve_file is not None:
                curve_file.write(json.dumps(point) + "\n")
                curve_file.flush()
            log(f"{method} {Path(task_path).stem} seed {seed}: " + json.dumps(point))

    try:
        res = learn_rollouts(problem, cfg, rng, on_row, judge_fns=bound.fns)
    finally:
        if curve_file is not None:
            curve_file.close()
    wall = time.perf_counter() - t0
    eval_rng = np.random.default_rng([seed, 7])
    final: dict[str, Any] = {}
    for h in sorted({horizon, task.eval.horizon or horizon}):
        traj, _ = run_policy(res.policy, final_episodes, h, eval_rng)
        ok = judge(task.spec, bound.fns, traj)
        lo, hi = wilson_interval(int(ok.sum()), final_episodes)
        final[str(h)] = {"success": float(ok.mean()), "ci95": [lo, hi]}
    summary = {
        "task": str(task_path),
        "method": method,
        "seed": seed,
        "horizon": horizon,
        "iterations": len(res.log),
        "env_steps": res.env_steps,
        "train_wall_s": round(wall, 1),
        "final_episodes": final_episodes,
        "final": final,
        "best_curve_success": max(p["success"] for p in res.curve) if res.curve else None,
        "config": {k: getattr(cfg, k) for k in cfg.__dataclass_fields__},
        "C": C if method == "spectrl" else None,
    }
    arrays, arch = res.policy.net.to_arrays()
    summary["architecture"] = arch
    if out_dir is not None:
        np.savez(out_dir / "policy.npz", **arrays)  # plain arrays: load with allow_pickle=False
        (out_dir / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    return summary


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m dirl_cli.methods.baselines")
    ap.add_argument("task")
    ap.add_argument("--method", choices=METHODS, required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--iterations", type=int, default=None)
    ap.add_argument("--final-episodes", type=int, default=1000)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    try:
        s = train_baseline(a.task, a.method, a.seed, a.iterations, a.out, a.final_episodes)
    except DirlError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(json.dumps({k: s[k] for k in ("method", "seed", "env_steps", "final")}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
