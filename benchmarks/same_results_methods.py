"""Same seed, same results: a fingerprint of every shipped task x every method on a tiny budget.

Trains each (task, method) pair through the real CLI (``python -m dirl_cli train``) in the
source tree given by ``--tree`` (default: this checkout), with a budget small enough that the
whole grid takes a few minutes, and prints one JSON object: for each pair the sha256 of
every weights/array file of the run (``*.safetensors``, ``*.npy``), the manifest's numbers
(path, total env steps, per-edge counts, the method's data without wall times) and the
learning-curve rows without ``wall_s``. Two trees that give the same JSON produced
bit-identical runs. A refactor is checked by running it on the old tree and the new one:

    git archive OLD | tar -x -C /tmp/old
    python benchmarks/same_results_methods.py --tree /tmp/old > old.json
    python benchmarks/same_results_methods.py > new.json
    python benchmarks/same_results_methods.py --diff old.json new.json

The tiny budgets are not meant to learn anything; they exercise every code path that
draws random numbers, trains and saves.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

HERE = Path(__file__).resolve().parents[1]

TASKS = [
    "specs/rooms9/phi1.yaml",
    "specs/rooms9/phi2.yaml",
    "specs/rooms9/phi4.yaml",
    "specs/rooms16-open/phi2.yaml",
    "specs/rooms16-blocked/phi3.yaml",
    "specs/pointmass/two-goals.yaml",
]

# Per method: the `train:` keys that make its run tiny (the method's own section included).
TINY: dict[str, dict] = {
    "dirl": {"episodes_per_edge": 1200, "estimate_episodes": 100},
    "spectrl": {"spectrl": {"iterations": 4, "eval_every": 2, "eval_episodes": 20}},
    "tltl": {"tltl": {"iterations": 4, "eval_every": 2, "eval_episodes": 20}},
    "qrm": {"qrm": {"env_steps": 1500, "eval_every": 500, "eval_episodes": 10,
                    "learning_starts": 200, "train_every": 100, "gradient_steps": 10}},
    "crm": {"crm": {"env_steps": 1500, "eval_every": 500, "eval_episodes": 10,
                    "learning_starts": 200, "train_every": 100, "gradient_steps": 10}},
    "hrm": {"hrm": {"env_steps": 1500, "eval_every": 500, "eval_episodes": 10,
                    "learning_starts": 200, "train_every": 100, "gradient_steps": 10}},
    "ravi": {"ravi": {"outer_iterations": 2, "option_episodes": 600, "smdp_rollouts": 10,
                      "sample_rollouts": 20, "region_samples": 20, "eval_episodes": 10}},
}

VOLATILE = ("wall", "time", "created", "versions", "finished", "started", "sha256_of_task")


def _strip(obj):
    """``obj`` without keys that change between identical runs (times, versions)."""
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items() if not any(w in k for w in VOLATILE)}
    if isinstance(obj, list):
        return [_strip(v) for v in obj]
    return obj


def _task_file(tree: Path, task: str, method: str, out: Path) -> Path:
    doc = yaml.safe_load((tree / task).read_text(encoding="utf-8"))
    env = doc["env"]
    if isinstance(env, str) and env.endswith(".yaml") and not Path(env).is_absolute():
        doc["env"] = str((tree / task).parent / env)  # a path relative to the shipped task
    train = dict(doc.get("train") or {})
    train["method"] = method
    for k, v in TINY[method].items():
        train[k] = {**(train.get(k) or {}), **v} if isinstance(v, dict) else v
    doc["train"] = train
    doc["eval"] = {**(doc.get("eval") or {}), "episodes": 50}
    doc["seed"] = 0
    path = out / f"{Path(task).parent.name}-{Path(task).stem}-{method}.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
    return path


def _fingerprint(run: Path) -> dict:
    files = {}
    for p in sorted(run.rglob("*")):
        if p.is_file() and p.suffix in (".safetensors", ".npy"):
            files[str(p.relative_to(run))] = hashlib.sha256(p.read_bytes()).hexdigest()
    m = json.loads((run / "manifest.json").read_text(encoding="utf-8"))
    keep = {k: m.get(k) for k in ("status", "path", "path_edges", "total_env_steps", "edges",
                                  "method_data")}
    curve = []
    if (run / "curve.jsonl").is_file():
        curve = [json.loads(line) for line in (run / "curve.jsonl").read_text().splitlines()]
    return {"files": files, "manifest": _strip(keep), "curve": _strip(curve)}


def run_grid(tree: Path, tasks: list[str], methods: list[str]) -> dict:
    result = {}
    env = {**os.environ, "PYTHONPATH": str(tree)}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for task in tasks:
            for method in methods:
                key = f"{task}::{method}"
                tf = _task_file(tree, task, method, tmp)
                run = tmp / f"run-{tf.stem}"
                p = subprocess.run(
                    [sys.executable, "-m", "dirl_cli", "train", str(tf), "--out", str(run), "-q"],
                    cwd=tree, env=env, capture_output=True, text=True,
                )
                if not (run / "manifest.json").is_file():
                    result[key] = {"exit": p.returncode, "error": p.stderr.strip()[-300:]}
                else:
                    result[key] = {"exit": p.returncode, **_fingerprint(run)}
                print(f"{key}: exit {p.returncode}", file=sys.stderr, flush=True)
    return result


def diff(a: dict, b: dict) -> int:
    bad = 0
    for key in sorted(set(a) | set(b)):
        if a.get(key) != b.get(key):
            bad += 1
            print(f"DIFFERENT {key}")
            for part in ("exit", "error", "files", "manifest", "curve"):
                if (a.get(key) or {}).get(part) != (b.get(key) or {}).get(part):
                    print(f"  {part}: {str((a.get(key) or {}).get(part))[:300]}")
                    print(f"  {' ' * len(part)}  {str((b.get(key) or {}).get(part))[:300]}")
    print(f"{len(set(a) | set(b)) - bad} identical, {bad} different")
    return 1 if bad else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", type=Path, default=HERE, help="source tree to run (default: this one)")
    ap.add_argument("--tasks", nargs="*", default=TASKS)
    ap.add_argument("--methods", nargs="*", default=list(TINY))
    ap.add_argument("--diff", nargs=2, type=Path, metavar=("OLD", "NEW"))
    args = ap.parse_args()
    if args.diff:
        old, new = (json.loads(p.read_text(encoding="utf-8")) for p in args.diff)
        return diff(old, new)
    print(json.dumps(run_grid(args.tree.resolve(), args.tasks, args.methods), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
