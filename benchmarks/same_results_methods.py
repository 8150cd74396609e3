"""Same seed, same results, for every method: train a few tasks with each of the seven
methods on tiny budgets in two source trees and compare what the runs saved.

    git archive REV | tar -x -C /tmp/base
    python benchmarks/same_results_methods.py /tmp/base          # the base tree against this one
    python benchmarks/same_results_methods.py --run > rows.jsonl  # this tree's rows only

A row per (task, method): the sha256 of every file the run saved (weights, states, pools,
resolved task and env files; not the logs), the manifest without its times and versions,
and the curve rows without their wall times. Two trees give the same results when every
weight, state and pool file and every manifest and curve number is the same; a resolved
task.yaml may differ where settings were added (the row says which keys).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TASKS = ["specs/rooms9/phi1.yaml", "specs/rooms9/phi2.yaml", "specs/pointmass/two-goals.yaml"]
METHODS = ["dirl", "spectrl", "tltl", "qrm", "crm", "hrm", "ravi"]
DIRL_BUDGET = 1500  # episodes per edge
TD3 = {"env_steps": 3000, "eval_every": 1000, "eval_episodes": 10, "learning_starts": 300,
       "train_every": 100, "gradient_steps": 10, "batch_size": 32}  # fmt: skip
ARS = {"iterations": 6, "eval_every": 3, "eval_episodes": 20, "directions": 6, "top": 3}
SMALL = {
    "spectrl": ARS,
    "tltl": ARS,
    "qrm": TD3,
    "crm": TD3,
    "hrm": TD3,
    "ravi": {"outer_iterations": 2, "option_episodes": 300, "smdp_rollouts": 10,
             "sample_rollouts": 20, "region_samples": 20, "eval_episodes": 10, "vi_sweeps": 50},
}  # fmt: skip
TIMES = {"created", "versions", "wall_s"}


def _plain(o):
    """A manifest or curve row without what differs from run to run (times, versions)."""
    if isinstance(o, dict):
        return {k: _plain(v) for k, v in o.items() if k not in TIMES and not k.endswith("_s")}
    if isinstance(o, list):
        return [_plain(v) for v in o]
    return o


def run(task_file: str, method: str) -> dict:
    try:  # the package layout since issue 28
        from dirl_cli.lifecycle.train import override, train
        from dirl_cli.task.config import load_task
    except ImportError:  # a tree from before it (the base of a comparison)
        from dirl_cli.config import load_task
        from dirl_cli.train import override, train

    budget = DIRL_BUDGET if method == "dirl" else None
    task = override(load_task(Path(task_file)), seed=0, method=method, episodes_per_edge=budget)
    if method in SMALL:
        cfg = dataclasses.replace(task.method_config, **SMALL[method])
        task = dataclasses.replace(task, method_config=cfg)
    row: dict = {"task": task_file, "method": method}
    with tempfile.TemporaryDirectory() as tmp:
        rd = Path(tmp) / "run"
        try:
            train(task, rd)
        except Exception as e:  # a refused task is a result too
            row["error"] = f"{type(e).__name__}: {e}"
        row["files"] = {
            str(p.relative_to(rd)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(rd.rglob("*"))
            if p.is_file() and p.name not in ("manifest.json", "lock", "curve.jsonl")
            and "logs" not in p.relative_to(rd).parts
        }  # fmt: skip
        if (rd / "manifest.json").exists():
            m = _plain(json.loads((rd / "manifest.json").read_text()))
            m["config"]["env_file"] = Path(m["config"]["env_file"]).name  # differs by tree
            row["manifest"] = m
        if (rd / "curve.jsonl").exists():
            lines = (rd / "curve.jsonl").read_text().splitlines()
            row["curve"] = [_plain(json.loads(x)) for x in lines]
    return row


def rows_of(tree: Path) -> list[dict]:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), "--run"],
        cwd=tree, env=env, capture_output=True, text=True, check=True,
    )  # fmt: skip
    return [json.loads(x) for x in out.stdout.splitlines() if x.strip()]


def differences(a: dict, b: dict) -> list[str]:
    out = [f"file {f}" for f in sorted(set(a["files"]) | set(b["files"]))
           if a["files"].get(f) != b["files"].get(f)]  # fmt: skip
    out += [k for k in ("error", "curve") if a.get(k) != b.get(k)]
    ma, mb = a.get("manifest") or {}, b.get("manifest") or {}
    out += [f"manifest.{k}" for k in sorted(set(ma) | set(mb)) if ma.get(k) != mb.get(k)]
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("base", nargs="?", type=Path, help="the other source tree")
    ap.add_argument("--run", action="store_true", help="print this tree's rows (JSON lines)")
    args = ap.parse_args()
    if args.run or args.base is None:
        for t in TASKS:
            for m in METHODS:
                print(json.dumps(run(t, m)), flush=True)
        return 0
    base, here = rows_of(args.base.resolve()), rows_of(ROOT)
    same_numbers = 0
    for a, b in zip(base, here, strict=True):
        diff = differences(a, b)
        same = all(d in ("file task.yaml", "manifest.config", "manifest.task_sha256") for d in diff)
        note = ", ".join(diff) or "identical"
        if diff and same:  # only the resolved settings differ: added keys are fine, values not
            ta, tb = a["manifest"]["config"], b["manifest"]["config"]
            sa, sb = ta["train"].get(a["method"]) or {}, tb["train"].get(b["method"]) or {}
            changed = [k for k in sa if k in sb and sa[k] != sb[k]]
            changed += [k for k in ta if k != "train" and ta[k] != tb.get(k)]
            changed += [
                k for k in ta["train"] if k != a["method"] and ta["train"][k] != tb["train"].get(k)
            ]
            same = not changed
            note = f"resolved settings gain {sorted(set(sb) - set(sa))}" + (
                f"; changed: {changed}" if changed else ""
            )
        same_numbers += same
        print(f"{'same' if same else 'DIFFERENT'}  {a['task']} {a['method']}: {note}")
    print(f"{same_numbers}/{len(base)} runs with the same weights, states, curves and numbers")
    return 0 if same_numbers == len(base) else 1


if __name__ == "__main__":
    sys.exit(main())
