"""Train the reward-machine methods and R-avi on a task and judge them with `dirl eval`'s
monitor: success, env steps, wall time, and the learning curve of every run.

    python benchmarks/rm_methods.py --methods qrm crm hrm --set env_steps=100000 --seeds 0
    python benchmarks/rm_methods.py --methods ravi --set outer_iterations=5 --seeds 0
    python benchmarks/rm_methods.py --task specs/rooms9/phi3.yaml --methods hrm
    python benchmarks/rm_methods.py --plot docs/benchmarks/curves-rm-rooms9-phi2.png
    python benchmarks/rm_methods.py --table       # markdown table of --json

``--set FIELD=VALUE`` sets a field of the method's config (fields a method does not have
are skipped for it). Runs go to ``benchmarks/out/rm_methods/<task>-<method>-s<seed>/`` and
one JSON line per run is appended to ``--json`` (default
``benchmarks/out/rm_methods/results.jsonl``). Success is that of ``dirl eval``: the final
policy on ``--episodes`` fresh rollouts of the task's eval horizon, judged by the spec.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import json
import shutil
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dirl_cli.lifecycle.evaluate import evaluate, load_run
from dirl_cli.lifecycle.train import override, train
from dirl_cli.methods import METHODS
from dirl_cli.task.config import load_task

OUT = Path(__file__).resolve().parent / "out" / "rm_methods"


def _value(text: str):
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def run_one(task_file: Path, method: str, seed: int, sets: dict, episodes: int) -> dict:
    task = override(load_task(task_file), seed=seed, method=method)
    cfg = task.method_config
    if cfg is not None:
        names = {f.name for f in dataclasses.fields(cfg)}
        cfg = dataclasses.replace(cfg, **{k: v for k, v in sets.items() if k in names})
        task = dataclasses.replace(task, method_config=cfg)
    run_dir = OUT / f"{task.name}-{method}-s{seed}"
    if run_dir.exists():
        shutil.rmtree(run_dir)
    t0 = time.perf_counter()
    manifest = train(task, run_dir)
    wall = time.perf_counter() - t0
    run = load_run(run_dir)
    try:
        res = evaluate(run, episodes, seed=0)
    finally:
        run.close()
    curve = [json.loads(x) for x in (run_dir / "curve.jsonl").read_text().splitlines()]
    return {
        "task": task.name,
        "method": method,
        "seed": seed,
        "config": dataclasses.asdict(cfg) if cfg is not None else None,
        "env_steps": manifest.total_env_steps,
        "wall_s": round(wall, 1),
        "success": res.rate,
        "ci95": list(res.ci95),
        "eval_episodes": res.episodes,
        "horizon": res.horizon,
        "curve": [(c["env_steps"], c["success"]) for c in curve],
    }


def plot(results: Path, out: Path) -> None:
    """Curves of every (task, method) in ``results``: mean success over seeds against mean
    env steps (each run's curve with (0, 0) prepended, cut to the shortest), band +- 1 std."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    rows = [json.loads(x) for x in results.read_text().splitlines() if x.strip()]
    groups: dict[tuple[str, str], list[list]] = {}
    for r in rows:
        groups.setdefault((r["task"], r["method"]), []).append([(0, 0.0), *r["curve"]])
    tasks = sorted({t for t, _ in groups})
    fig, axes = plt.subplots(1, len(tasks), figsize=(6 * len(tasks), 4), squeeze=False)
    for ax, task in zip(axes[0], tasks, strict=True):
        for (t, method), curves in sorted(groups.items()):
            if t != task:
                continue
            k = min(len(c) for c in curves)
            x = np.array([[p[0] for p in c[:k]] for c in curves], dtype=float).mean(0)
            y = np.array([[p[1] for p in c[:k]] for c in curves], dtype=float)
            (line,) = ax.plot(x, y.mean(0), label=f"{method} ({len(curves)} seeds)")
            ax.fill_between(x, np.clip(y.mean(0) - y.std(0), 0, 1), np.clip(y.mean(0) + y.std(0), 0, 1), alpha=0.2,
                            color=line.get_color())  # fmt: skip
        ax.set_xscale("symlog", linthresh=1e4)
        ax.set_title(task)
        ax.set_xlabel("environment steps (linear to 10k, log beyond)")
        ax.set_ylabel("success (spec's monitor)")
        ax.set_ylim(-0.02, 1.02)
        ax.legend()
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)


def table(results: Path) -> str:
    """One markdown row per (task, method): final success per seed, env steps, wall time,
    and the env steps of the first curve point at success >= 0.9 (per seed)."""
    rows = [json.loads(x) for x in results.read_text().splitlines() if x.strip()]
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["task"], r["method"]), []).append(r)
    out = [
        "| task | method | seeds | success (dirl eval, per seed) | env steps | wall s | "
        "first curve point >= 0.9 |",
        "|---|---|---|---|---|---|---|",
    ]
    for (task, method), rs in groups.items():
        rs = sorted(rs, key=lambda r: r["seed"])
        first = [next((f"{x / 1e3:.0f}k" for x, y in r["curve"] if y >= 0.9), "never") for r in rs]
        seeds = ", ".join(str(r["seed"]) for r in rs)
        succ = ", ".join(f"{r['success']:.3f}" for r in rs)
        steps = ", ".join(f"{r['env_steps'] / 1e6:.2f} M" for r in rs)
        wall = ", ".join(f"{r['wall_s']:.0f}" for r in rs)
        out.append(
            f"| {task} | {method} | {seeds} | {succ} | {steps} | {wall} | {', '.join(first)} |"
        )
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", type=Path, default=Path("specs/rooms9/phi2.yaml"))
    ap.add_argument("--methods", nargs="+", default=["qrm", "crm", "hrm", "ravi"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0])
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE")
    ap.add_argument("--episodes", type=int, default=500, help="eval rollouts of the final policy")
    ap.add_argument("--json", type=Path, default=OUT / "results.jsonl")
    ap.add_argument("--plot", type=Path, help="draw the curves in --json to this file and stop")
    ap.add_argument("--table", action="store_true", help="print --json as a markdown table")
    args = ap.parse_args()
    if args.table:
        print(table(args.json))
        return
    if args.plot is not None:
        plot(args.json, args.plot)
        return
    sets = dict(kv.split("=", 1) for kv in args.set)
    sets = {k: _value(v) for k, v in sets.items()}
    for m in args.methods:
        if m not in METHODS:
            ap.error(f"unknown method {m}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    for method in args.methods:
        for seed in args.seeds:
            row = run_one(args.task, method, seed, sets, args.episodes)
            with args.json.open("a") as f:
                f.write(json.dumps(row) + "\n")
            print(
                f"{row['task']} {method} seed {seed}: success {row['success']:.3f} "
                f"[{row['ci95'][0]:.3f}, {row['ci95'][1]:.3f}] ({row['eval_episodes']} rollouts), "
                f"{row['env_steps']:,} env steps, {row['wall_s']} s",
                flush=True,
            )


if __name__ == "__main__":
    main()
