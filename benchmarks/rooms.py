"""Train every rooms task of the paper over its budgets and seeds; write a CSV, learning
curves and the sample-complexity plot.

    python benchmarks/rooms.py --out benchmarks/out/rooms            # everything (long)
    python benchmarks/rooms.py --tasks rooms9/phi5 --seeds 0 1 --budgets 30000

Each job is one `dirl train` of one task at one budget (episodes per edge) and seed, then
a 1000-episode `dirl eval`. Jobs run on a local process pool (one per core).
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from dispatch import make_dispatcher  # noqa: E402

PAPER_BUDGETS = {
    "rooms9": [3000, 6000, 12000, 18000, 24000, 30000],
    "rooms16-open": [6000, 12000, 24000, 48000, 60000, 72000],
    "rooms16-blocked": [6000, 12000, 24000, 48000, 60000, 72000],
}
TASKS = [f"{env}/phi{i}" for env in PAPER_BUDGETS for i in range(1, 6)]
EDGES = {"phi1": 2, "phi2": 4, "phi3": 8, "phi4": 12, "phi5": 16}
FIELDS = [
    "task",
    "env",
    "spec",
    "edges",
    "budget",
    "seed",
    "status",
    "success",
    "ci_lo",
    "ci_hi",
    "episodes",
    "env_steps",
    "train_wall_s",
    "eval_wall_s",
    "path",
]


def run_job(job: dict) -> dict:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from dirl_cli.config import load_task
    from dirl_cli.errors import TrainingError
    from dirl_cli.evaluate import evaluate, load_run
    from dirl_cli.graph import build_graph
    from dirl_cli.train import override, train

    task = override(
        load_task(ROOT / "specs" / f"{job['task']}.yaml"),
        seed=job["seed"],
        episodes_per_edge=job["budget"],
    )
    if job.get("learner"):  # --learner KEY=VALUE settings
        import dataclasses

        task = dataclasses.replace(task, learner=dataclasses.replace(task.learner, **job["learner"]))
    run_dir = (
        Path(job["out"])
        / "runs"
        / f"{job['task'].replace('/', '-')}-k{job['budget']}-s{job['seed']}"
    )
    row = {
        "task": job["task"],
        "env": job["task"].split("/")[0],
        "spec": job["task"].split("/")[1],
        "edges": len(build_graph(task.spec).edges),
        "budget": job["budget"],
        "seed": job["seed"],
    }
    if task.train.algo == "td3":
        import torch

        torch.set_num_threads(1)
    t0 = time.perf_counter()
    try:
        if (run_dir / "manifest.json").exists():
            manifest = train(run_dir=run_dir, resume=True)
        else:
            manifest = train(task, run_dir)
    except TrainingError:
        from dirl_cli.checkpoint import read_manifest

        manifest = read_manifest(run_dir)
        row.update(
            status="failed",
            success=0.0,
            ci_lo=0.0,
            ci_hi=0.0,
            episodes=0,
            env_steps=manifest.total_env_steps,
            train_wall_s=round(time.perf_counter() - t0, 2),
            eval_wall_s=0.0,
            path="",
        )
        return row
    train_wall = time.perf_counter() - t0
    t1 = time.perf_counter()
    run = load_run(run_dir)
    res = evaluate(run, 1000, seed=1000 + job["seed"])
    run.close()
    lo, hi = res.ci95
    row.update(
        status="ok",
        success=res.rate,
        ci_lo=lo,
        ci_hi=hi,
        episodes=res.episodes,
        env_steps=manifest.total_env_steps,
        train_wall_s=round(train_wall, 2),
        eval_wall_s=round(time.perf_counter() - t1, 2),
        path="-".join(map(str, manifest.path)),
    )
    return row


def plots(rows: list[dict], out: Path, thresholds=(0.7, 0.8, 0.9)) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    for env in PAPER_BUDGETS:
        env_rows = [r for r in rows if r["env"] == env]
        if not env_rows:
            continue
        specs = sorted({r["spec"] for r in env_rows})
        fig, axes = plt.subplots(1, len(specs), figsize=(4 * len(specs), 3.2), squeeze=False)
        for ax, spec in zip(axes[0], specs, strict=True):
            rs = [r for r in env_rows if r["spec"] == spec]
            budgets = sorted({r["budget"] for r in rs})
            xs, ys, es = [], [], []
            for b in budgets:
                pts = [r for r in rs if r["budget"] == b]
                xs.append(np.mean([float(r["env_steps"]) for r in pts]))
                ys.append(np.mean([float(r["success"]) for r in pts]))
                es.append(np.std([float(r["success"]) for r in pts]))
            ax.errorbar(xs, ys, yerr=es, marker="o", capsize=3)
            ax.set_title(f"{env} {spec}")
            ax.set_xlabel("env steps (all counted)")
            ax.set_ylim(-0.05, 1.05)
            ax.grid(alpha=0.3)
        axes[0][0].set_ylabel("success (1000 rollouts)")
        fig.tight_layout()
        fig.savefig(out / f"curves-{env}.png", dpi=110)
        plt.close(fig)
        # sample complexity: env steps to reach success >= z against the number of edges
        fig, ax = plt.subplots(figsize=(4.5, 3.5))
        for z in thresholds:
            xs, ys = [], []
            for spec in specs:
                per_seed = []
                for seed in sorted({r["seed"] for r in env_rows}):
                    ok = sorted(
                        (int(r["budget"]), float(r["env_steps"]))
                        for r in env_rows
                        if r["spec"] == spec and r["seed"] == seed and float(r["success"]) >= z
                    )
                    if ok:
                        per_seed.append(ok[0][1])
                if per_seed:
                    xs.append(EDGES[spec])
                    ys.append(np.mean(per_seed))
            if xs:
                ax.plot(xs, ys, marker="o", label=f"success >= {z}")
        ax.set_xlabel("edges in the abstract graph")
        ax.set_ylabel("env steps")
        ax.set_title(f"sample complexity, {env}")
        ax.legend()
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(out / f"sample-complexity-{env}.png", dpi=110)
        plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "out" / "rooms")
    ap.add_argument("--tasks", nargs="*", default=TASKS, help="e.g. rooms9/phi5")
    ap.add_argument("--seeds", nargs="*", type=int, default=[0, 1, 2, 3, 4])
    ap.add_argument(
        "--budgets",
        nargs="*",
        type=int,
        default=None,
        help="episodes per edge (default: the paper's k values for each world)",
    )
    ap.add_argument(
        "--learner",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="learner settings for every job, VALUE in YAML (e.g. giveup_patience=null)",
    )
    ap.add_argument("--dispatch", default="process", choices=["serial", "process"])
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--no-plots", action="store_true", help="write the CSV only")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    import yaml

    learner = {}
    for item in args.learner:
        key, sep, value = item.partition("=")
        if not sep:
            ap.error(f"--learner {item!r}: expected KEY=VALUE")
        learner[key] = yaml.safe_load(value)
    jobs = [
        {"task": t, "seed": s, "budget": b, "out": str(args.out), "learner": learner}
        for t in args.tasks
        for b in (args.budgets or PAPER_BUDGETS.get(t.split("/")[0], [30000]))
        for s in args.seeds
    ]
    csv_path = args.out / "results.csv"
    done = {}
    if csv_path.exists():
        with open(csv_path) as f:
            for r in csv.DictReader(f):
                done[(r["task"], int(r["budget"]), int(r["seed"]))] = r
    todo = [j for j in jobs if (j["task"], j["budget"], j["seed"]) not in done]
    print(f"{len(jobs)} jobs, {len(todo)} to run, {len(done)} already in {csv_path}", flush=True)
    new_file = not csv_path.exists()
    t0 = time.perf_counter()
    with open(csv_path, "a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        if new_file:
            w.writeheader()
        for row in make_dispatcher(args.dispatch, args.workers).run(run_job, todo):
            w.writerow(row)
            f.flush()
            done[(row["task"], row["budget"], row["seed"])] = row
            print(
                f"{row['task']:22s} k={row['budget']:6d} seed={row['seed']} {row['status']:6s} "
                f"success={float(row['success']):.3f} steps={int(row['env_steps']):>9,} "
                f"train={float(row['train_wall_s']):6.1f}s  [{time.perf_counter() - t0:7.0f}s]",
                flush=True,
            )
    if not args.no_plots:
        plots(list(done.values()), args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
