"""A Fetch task trained by two (or more) source trees side by side, in one run: train wall,
train CPU, env steps, chosen path and judged success of each.

Each version is ``NAME=TREE`` (its ``dirl_cli`` imported from TREE, its spec
``TREE/specs/fetch/TASK.yaml``), optionally ``NAME=TREE:bf16=true|false`` (the spec with
``train.td3.bf16`` set, written next to the run). Each version's processes run in its TREE
(``python -m`` puts the working directory first on ``sys.path``, before ``PYTHONPATH``: run
from another checkout they would import that checkout's ``dirl_cli``), and the script
checks first that ``dirl_cli`` imports from TREE there. The versions' ``dirl train`` processes
start together, one per version (``OMP_NUM_THREADS=1``, ``nice -n 10``), so they share
the machine's load alike; each is timed by this script (wall, and user + system CPU of the
process from ``os.wait4``), then ``dirl eval --json`` reads the success that training
judged (the task's eval episodes and horizon). One JSON line per version, then the ratios
of train wall and train CPU to the first version's.

    python benchmarks/fetch_task_pair.py --task pick-and-place --k 1000 --seed 0 \\
        --out OUT old=BASE new=. new-fp32=.:bf16=false
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import yaml


def spec_for(tree: Path, task: str, bf16: str | None, out: Path, name: str) -> Path:
    spec = tree / "specs" / "fetch" / f"{task}.yaml"
    if bf16 is None:
        return spec
    data = yaml.safe_load(spec.read_text())
    data["train"].setdefault("td3", {})["bf16"] = bf16 == "true"
    path = out / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def imported_from(tree: Path, env: dict[str, str]) -> Path:
    """The ``dirl_cli`` package that ``python -m dirl_cli`` run in ``tree`` imports."""
    run = subprocess.run([sys.executable, "-c", "import dirl_cli; print(dirl_cli.__file__)"],
                         env=env, cwd=tree, capture_output=True, text=True)  # fmt: skip
    if run.returncode != 0:
        return Path("(none: " + (run.stderr.strip().splitlines() or ["?"])[-1] + ")")
    return Path(run.stdout.strip()).resolve().parent


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("versions", nargs="+", help="NAME=TREE or NAME=TREE:bf16=true|false")
    ap.add_argument("--task", default="pick-and-place")
    ap.add_argument("--k", type=int, default=1000, help="episodes per edge")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    args.out = args.out.resolve()  # the processes run in their trees
    args.out.mkdir(parents=True, exist_ok=True)

    runs = []  # every version checked before any starts
    for v in args.versions:
        name, _, rest = v.partition("=")
        tree, _, opt = rest.partition(":")
        bf16 = opt.split("=", 1)[1] if opt.startswith("bf16=") else None
        tree_p = Path(tree).resolve()
        env = {**os.environ, "PYTHONPATH": str(tree_p), "OMP_NUM_THREADS": "1"}
        pkg = imported_from(tree_p, env)
        if pkg != tree_p / "dirl_cli":
            print(f"fetch_task_pair.py: version {v!r}: dirl_cli imports from {pkg}, not from "
                  f"{tree_p}; give a tree that holds dirl_cli/", file=sys.stderr)  # fmt: skip
            return 1
        runs.append((name, tree_p, env, spec_for(tree_p, args.task, bf16, args.out, name)))

    procs = {}
    for name, tree_p, env, spec in runs:
        cmd = ["nice", "-n", "10", sys.executable, "-m", "dirl_cli", "train", str(spec),
               "--episodes-per-edge", str(args.k), "--seed", str(args.seed), "--no-store",
               "-q", "--out", str(args.out / name)]  # fmt: skip
        log = open(args.out / f"{name}.log", "w")  # closed when the process ends
        procs[name] = (subprocess.Popen(cmd, env=env, cwd=tree_p, stdout=log, stderr=log),
                       time.time(), tree_p, log)  # fmt: skip

    rows = {}
    pending = {p.pid: name for name, (p, *_) in procs.items()}
    while pending:
        pid, status, usage = os.wait4(-1, 0)
        if pid not in pending:
            continue
        name = pending.pop(pid)
        _, t0, tree, log = procs[name]
        log.close()
        rows[name] = {"version": name, "tree": str(tree), "rc": os.waitstatus_to_exitcode(status),
                      "train_wall_s": round(time.time() - t0, 1),
                      "train_cpu_s": round(usage.ru_utime + usage.ru_stime, 1)}  # fmt: skip
    for name, row in rows.items():
        run = args.out / name
        man = run / "manifest.json"
        if man.exists():
            m = json.loads(man.read_text())
            row |= {"env_steps": m.get("total_env_steps"), "path": m.get("path"),
                    "search_wall_s": m.get("search_wall_s")}  # fmt: skip
        tree = procs[name][2]
        ev = subprocess.run(
            [sys.executable, "-m", "dirl_cli", "eval", str(run), "--json"],
            env={**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1"},
            cwd=tree, capture_output=True, text=True,
        )  # fmt: skip
        try:
            row["eval"] = json.loads(ev.stdout)
        except json.JSONDecodeError:
            row["eval"] = (ev.stdout + ev.stderr).strip().splitlines()[-1:]
        print(json.dumps(row), flush=True)
    first = rows[args.versions[0].partition("=")[0]]
    for name, row in rows.items():
        print(f"{name}: train wall {row['train_wall_s'] / first['train_wall_s']:.2f}x, "
              f"train CPU {row['train_cpu_s'] / first['train_cpu_s']:.2f}x the first's")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
