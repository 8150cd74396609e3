"""Train issue-27 tasks with each violation charge, seeds apart, and print one table row per
run: env steps, CPU seconds of the whole training (judged rollouts included), the judged
success on 1000 rollouts with its 95% interval, and which rule stopped each edge.

    python benchmarks/issue27/charges.py benchmarks/issue27/cart-issue.yaml --seeds 0 1 2
    python benchmarks/issue27/charges.py TASK ... --charges default stay worst

``default`` leaves ``train.violation_worst`` as the task resolves it (on where actions are
Discrete); ``stay`` sets it false (the violating step's own reward), ``worst`` true. Each run
is a fresh process (``--one``), with no edge store; run directories go to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CHARGES = {"default": None, "stay": False, "worst": True}


def one(task_file: str, seed: int, charge: str, out: str) -> None:
    sys.path.insert(0, str(ROOT))
    from dirl_cli.core.errors import TrainingError
    from dirl_cli.lifecycle.train import override, train
    from dirl_cli.task.config import load_task

    task = override(load_task(task_file), seed=seed)
    if charge != "default":
        task = replace(task, train=replace(task.train, violation_worst=CHARGES[charge]))
    try:
        train(task, Path(out))
    except TrainingError as e:
        print(f"failed: {str(e).splitlines()[0]}", file=sys.stderr)


def row(task_file: str, seed: int, charge: str, out: Path) -> str:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(
        [sys.executable, __file__, "--one", task_file, str(seed), charge, str(out)],
        check=True,
        stderr=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
    )
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    m = json.loads((out / "manifest.json").read_text())
    stops = ", ".join(f"{k} {e['successes']}/{e['episodes']} ({e.get('stop_rule')})"
                      for k, e in m["edges"].items())  # fmt: skip
    curve = (out / "curve.jsonl").read_text().splitlines() if (out / "curve.jsonl").exists() else []
    if curve and m.get("path"):
        c = json.loads(curve[-1])
        judged = f"{c['success']:.3f} [{c['ci95'][0]:.3f}, {c['ci95'][1]:.3f}]"
    else:
        judged = "no path"
    name = Path(task_file).stem
    return (f"| {name} | {seed} | {charge} | {m['total_env_steps']:,} | {cpu:.1f} | {judged} "
            f"| {stops} |")  # fmt: skip


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--one":
        one(sys.argv[2], int(sys.argv[3]), sys.argv[4], sys.argv[5])
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tasks", nargs="+")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--charges", nargs="+", choices=sorted(CHARGES), default=["default"])
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args()
    out = a.out or Path(tempfile.mkdtemp(prefix="charges-"))
    print("| task | seed | charge | env steps | CPU s | judged, 1000 rollouts [95% CI] | edges |")
    print("|---|---|---|---|---|---|---|")
    for t in a.tasks:
        for charge in a.charges:
            for s in a.seeds:
                run = out / f"{Path(t).stem}-{charge}-{s}"
                print(row(t, s, charge, run), flush=True)


if __name__ == "__main__":
    main()
