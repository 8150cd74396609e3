"""Train and evaluate rooms tasks over seeds; one JSON line per task x seed.

    nice -n 10 python benchmarks/rooms_reach.py shipped --seeds 0-4 > OUT/shipped.jsonl
    nice -n 10 python benchmarks/rooms_reach.py TASK.yaml ... --seeds 0-2 > OUT/family.jsonl
    python benchmarks/rooms_reach.py --compare BEFORE.jsonl AFTER.jsonl
    python benchmarks/rooms_reach.py --summary OUT/family.jsonl

``shipped``: every task file under dirl_cli/data/specs/rooms*. Each row: task, seed,
whether ``dirl check`` refused it (``refused``: its first line), the training's status,
the path, total env steps, the success of 1000 evaluation rollouts (``dirl eval``'s
defaults; null when training found no path), and per trained edge [successes, estimate
episodes, env steps, steps per edge, weights sha256], and the retries of each retried edge. No edge store: every edge is
trained, unless ``--store`` names one the runs share (the same records: an edge's key
holds everything that decides it). ``--compare`` prints, per task x seed, the two rows' success and env steps and
whether every edge record is identical; ``--summary`` one line per task: its spec, the
success of each seed, the mean env steps, the step limits its edges had, the edges of each
seed's path (more than the spec's where DiRL split an edge into legs) and the retries of all
its runs.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def seeds(text: str) -> list[int]:
    """``0-4`` or ``0,2`` as dirl's own commands read them."""
    from dirl_cli.cli.common import int_list

    return int_list(text, "--seeds")


def task_files(tasks: list[str]) -> list[Path]:
    """The task files named: ``shipped`` for every shipped rooms task, else a path."""
    files: list[Path] = []
    for t in tasks:
        if t == "shipped":
            files += sorted((ROOT / "dirl_cli" / "data" / "specs").glob("rooms*/*.yaml"))
        else:
            files.append(Path(t).resolve())
    return files


def run(task_file: Path, seed: int, store_dir: Path | None = None) -> dict:
    from dirl_cli.core.errors import DirlError, TrainingError
    from dirl_cli.lifecycle.evaluate import evaluate, load_run
    from dirl_cli.lifecycle.train import override, train
    from dirl_cli.run.checkpoint import read_manifest
    from dirl_cli.task.config import load_task

    task = override(load_task(task_file), seed=seed)
    row: dict = {"task": str(task_file.relative_to(ROOT) if task_file.is_relative_to(ROOT)
                              else task_file), "seed": seed}  # fmt: skip
    refused = _refused(task)
    row["refused"] = refused
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) / "run"
        store = None
        if store_dir is not None:
            from dirl_cli.store import EdgeStore

            store = EdgeStore(store_dir)
        try:
            train(task, run_dir, store=store)
        except TrainingError:
            pass  # a failed search is a result too
        except DirlError as e:  # refused before training
            row.update(status="refused", path=None, total_env_steps=0, success=None, edges={},
                       error=str(e).splitlines()[0])  # fmt: skip
            return row
        m = read_manifest(run_dir)
        success = None
        if m.complete:
            loaded = load_run(run_dir)
            try:
                success = evaluate(loaded, 1000, seed=0).rate
            finally:
                loaded.bound.close()
    edges = {
        k: [
            r.successes,
            r.episodes,
            r.env_steps,
            getattr(r, "steps_per_edge", None),
            r.weights_sha256,
        ]
        for k, r in m.edges.items()
    }
    row.update(status=m.status, path=m.path, total_env_steps=m.total_env_steps,
               success=success, edges=edges,
               retries={k: len(r.retries) for k, r in m.edges.items() if r.retries})  # fmt: skip
    return row


def _refused(task) -> str | None:
    """The first line of what ``dirl check`` refuses in the task (every route of its graph
    passes an empty subgoal or an edge that cannot succeed), or None (it passes)."""
    try:
        from dirl_cli.task.regions import empty_regions
    except ImportError:
        return None
    report = empty_regions(task)
    if report is None or not getattr(report, "blocks_every_path", False):
        return None
    return report.lines()[0]


def compare(before: Path, after: Path) -> int:
    def rows(p: Path) -> dict:
        return {(r["task"], r["seed"]): r for r in map(json.loads, p.read_text().splitlines())}

    a, b = rows(before), rows(after)
    worse = 0
    print("| task | seed | success before | after | env steps before | after | edges |")
    print("|---|---|---|---|---|---|---|")
    for k in sorted(a):
        if k not in b:
            continue
        x, y = a[k], b[k]

        def plain(edges):  # successes, episodes, env steps, weights: not the recorded steps
            return {e: v[:3] + v[4:] for e, v in edges.items()}

        same = "identical" if plain(x["edges"]) == plain(y["edges"]) else "differ"
        sx, sy = x["success"] or 0.0, y["success"] or 0.0
        worse += sy < sx - 1e-12 or y["total_env_steps"] > x["total_env_steps"]
        print(f"| {k[0]} | {k[1]} | {sx:.3f} | {sy:.3f} | {x['total_env_steps']:,} | "
              f"{y['total_env_steps']:,} | {same} |")  # fmt: skip
    print(f"\n{worse} of {len(a)} runs worse (lower success or more env steps)")
    return 0


def summary(path: Path) -> int:
    import yaml

    rows = [json.loads(x) for x in path.read_text().splitlines() if x.strip()]
    by: dict[str, list] = {}
    for r in rows:
        by.setdefault(r["task"], []).append(r)
    cols = (
        "task | spec | success per seed | mean env steps | edge step limits | path edges | retries"
    )
    print(f"| {cols} |")
    print("|---|---|---|---|---|---|---|")
    low = []
    for task, rs in by.items():
        p = Path(task) if Path(task).is_absolute() else ROOT / task
        spec = yaml.safe_load(p.read_text())["spec"] if p.exists() else "?"
        succ = [r["success"] for r in rs]
        low += [s for s in succ if s is not None]
        shown = ", ".join("refused" if r["status"] == "refused" else
                          ("failed" if s is None else f"{s:.3f}") for r, s in zip(rs, succ, strict=True))  # fmt: skip
        steps = sum(r["total_env_steps"] for r in rs) / len(rs)
        limits = sorted({v[3] for r in rs for v in r["edges"].values() if v[3]})
        hops = ", ".join(str(len(r["path"]) - 1) if r.get("path") else "-" for r in rs)
        retried = sum(n for r in rs for n in (r.get("retries") or {}).values())
        print(f"| {p.stem} | `{spec}` | {shown} | {steps:,.0f} | {', '.join(map(str, limits))} | "
              f"{hops} | {retried} |")  # fmt: skip
    runs = len(rows)
    good = sum(1 for r in rows if (r["success"] or 0) >= 0.9)
    print(
        f"\n{good} of {runs} runs at >= 0.9; lowest success {min(low) if low else float('nan'):.3f}"
    )
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("tasks", nargs="*", help="task files, or `shipped`")
    ap.add_argument("--seeds", default="0-2", type=seeds, help="e.g. 0-4 or 0,2")
    ap.add_argument("--compare", nargs=2, type=Path, metavar=("BEFORE", "AFTER"))
    ap.add_argument("--summary", type=Path, metavar="ROWS")
    ap.add_argument(
        "--store",
        type=Path,
        help="an edge store the runs share (the same results, "
        "each reused edge at its own cost; default: none, every edge trained)",
    )
    args = ap.parse_args()
    if args.compare:
        return compare(*args.compare)
    if args.summary:
        return summary(args.summary)
    for f in task_files(args.tasks):
        for s in args.seeds:
            print(json.dumps(run(f, s, args.store)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
