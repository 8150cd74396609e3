"""Markdown table of a `dirl compare` directory (its curves.csv).

    python benchmarks/summarize_compare.py benchmarks/results/paper_compare/rooms9/curves.csv

Per task and method (every method in the table: DiRL, SPECTRL, TLTL, QRM, CRM, HRM,
R-avi; a method that refused a task, as R-avi does 9-rooms phi1, has no rows): final
success (the sweep's evaluation of the returned policy, the task's eval.episodes fresh
rollouts at its eval horizon) as mean (min) over seeds, env steps, the env steps at which each run's curve first reaches 0.7 (mean over the seeds
that do; how many do), and the baselines' mean curve at DiRL's steps (DiRL's largest k,
mean over seeds) next to DiRL's own success there. Success is always the spec's (R-avi's
``reach_final`` is not in curves.csv).
"""

from __future__ import annotations

import statistics as st
import sys
from collections import defaultdict
from pathlib import Path

from dirl_cli.sweep.compare import mean_curve, read_curves


def main(path: str) -> None:
    rows = read_curves(Path(path))
    by: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for r in rows:
        by[(r["task"], r["method"])].append(r)
    tasks = sorted({t for t, _ in by}, key=lambda t: (len(t), t))
    print(
        "| task | method | seeds | final success mean (min) | env steps | first >= 0.7 at"
        " (seeds) | curve at DiRL's steps |"
    )
    print("|---|---|---|---|---|---|---|")
    for task in tasks:
        dirl = by.get((task, "dirl"), [])
        k = max((int(r["budget"]) for r in dirl), default=None)
        dfin = [r for r in dirl if r["kind"] == "final" and int(r["budget"]) == k]
        dx = st.mean(float(r["env_steps"]) for r in dfin) if dfin else None
        for method in sorted({m for t, m in by if t == task}):
            rs = by[(task, method)]
            if method == "dirl":
                rs = [r for r in rs if int(r["budget"]) == k]
            fin = [r for r in rs if r["kind"] == "final"]
            succ = [float(r["success"] or 0) for r in fin]
            steps = st.mean(float(r["env_steps"]) for r in fin)
            runs: dict[str, list[tuple[float, float]]] = defaultdict(list)
            for r in rs:
                src = "final" if method == "dirl" else "curve"
                if r["kind"] == src:
                    runs[r["run_dir"]].append((float(r["env_steps"]), float(r["success"] or 0)))
            first = [min((x for x, y in pts if y >= 0.7), default=None) for pts in runs.values()]
            hit = [x for x in first if x is not None]
            at = ""
            if method == "dirl" and dx is not None:
                at = f"{st.mean(succ):.2f} (its own, {dx / 1e6:.2f} M)"
            elif dx is not None and runs:
                _, mean, _ = mean_curve(list(runs.values()), at=dx)
                at = f"{mean[0]:.2f}"
            reach = f"{st.mean(hit) / 1e6:.2f} M ({len(hit)}/{len(first)})" if hit else "never"
            print(
                f"| {task} | {method} | {len(fin)} | {st.mean(succ):.3f} ({min(succ):.3f}) | "
                f"{steps / 1e6:.2f} M | {reach} | {at} |"
            )


if __name__ == "__main__":
    main(sys.argv[1])
