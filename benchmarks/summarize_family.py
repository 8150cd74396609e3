"""Markdown tables of task-family sweeps (benchmarks/task_family.py), or of two rooms.py
grids side by side (before / after).

    python benchmarks/summarize_family.py family OUT/random OUT/random-runs
    python benchmarks/summarize_family.py compare BEFORE AFTER

``family``: one row per task file of the family directory: world, spec, how it was made,
per seed the eval success and env steps, the smallest success; then the runs below 0.9
and below 0.95, and the edges any run retried, did not train or stopped on a plateau.
``compare``: per task, the mean (min) success and mean env steps of each grid, and the
runs whose success fell by more than 0.005 or whose steps grew.
"""

from __future__ import annotations

import csv
import json
import statistics as st
import sys
from pathlib import Path


def rows(out: Path) -> list[dict]:
    with open(out / "results.csv") as f:  # jobs not run yet are left out
        return [r for r in csv.DictReader(f) if r["status"] not in ("pending", "running")]


def _success(r: dict) -> float:
    return float(r["success"]) if r["status"] == "ok" and r["success"] else 0.0


def _yaml_field(text: str, key: str) -> str:
    for line in text.splitlines():
        if line.startswith(key + ":"):
            return line.split(":", 1)[1].strip().strip('"')
    return ""


def family(tasks: Path, out: Path) -> None:
    by_task: dict[str, list[dict]] = {}
    for r in rows(out):
        by_task.setdefault(Path(r["task"]).name, []).append(r)
    print("| task | world | spec | made of | success per seed | env steps per seed (M) | min |")
    print("|---|---|---|---|---|---|---|")
    runs = []
    for f in sorted(tasks.glob("*.yaml")):
        text = f.read_text()
        rs = sorted(by_task.get(f.stem, []), key=lambda r: int(r["seed"]))
        runs += rs
        succ = [_success(r) for r in rs]
        steps = [int(float(r["env_steps"] or 0)) / 1e6 for r in rs]
        print(
            f"| {f.stem} | {_yaml_field(text, 'env')} | `{_yaml_field(text, 'spec')}` | "
            f"{_yaml_field(text, 'description')} | {', '.join(f'{s:.3f}' for s in succ)} | "
            f"{', '.join(f'{s:.2f}' for s in steps)} | {min(succ, default=0):.3f} |"
        )
    succ = [_success(r) for r in runs]
    print()
    print(f"{len(runs)} runs of {len({Path(r['task']).name for r in runs})} tasks; "
          f"mean success {st.mean(succ):.4f}; {sum(s >= 0.9 for s in succ)} runs >= 0.9, "
          f"{sum(s >= 0.95 for s in succ)} >= 0.95; mean env steps "
          f"{st.mean(int(float(r['env_steps'] or 0)) for r in runs) / 1e6:.2f} M")  # fmt: skip
    for r in runs:
        if _success(r) < 0.95:
            print(f"- below 0.95: {Path(r['task']).name} seed {r['seed']}: {r['status']} "
                  f"{_success(r):.3f}")  # fmt: skip
    print()
    for r in runs:
        for line in _edge_notes(Path(r["run_dir"])):
            print(f"- {Path(r['task']).name} s{r['seed']}: {line}")


def _edge_notes(run: Path) -> list[str]:
    try:
        m = json.loads((run / "manifest.json").read_text())
    except (OSError, ValueError):
        return []
    out = []
    for k, e in m.get("edges", {}).items():
        stop = e.get("stop", "")
        if e.get("retries"):
            tries = "; ".join(t["stop"] for t in e["retries"])
            out.append(
                f"edge {k} [{e['target']}] retried {len(e['retries'])}x ({tries}); then {stop}, p = {e['estimate']:.3f}"
            )
        elif stop.startswith(("not trained", "plateau")):
            out.append(f"edge {k} [{e['target']}]: {stop}, p = {e['estimate']:.3f}")
    return out


def compare(before: Path, after: Path) -> None:
    b = {(r["task"], r["seed"]): r for r in rows(before)}
    a = {(r["task"], r["seed"]): r for r in rows(after)}
    tasks = sorted({t for t, _ in b} & {t for t, _ in a})
    print("| task | success before, mean (min) | after | env steps before (M) | after | ratio |")
    print("|---|---|---|---|---|---|")
    worse = []
    total_b = total_a = 0
    for t in tasks:
        seeds = sorted({s for tt, s in a if tt == t} & {s for tt, s in b if tt == t}, key=int)
        sb = [_success(b[t, s]) for s in seeds]
        sa = [_success(a[t, s]) for s in seeds]
        nb = [int(float(b[t, s]["env_steps"] or 0)) for s in seeds]
        na = [int(float(a[t, s]["env_steps"] or 0)) for s in seeds]
        total_b += sum(nb)
        total_a += sum(na)
        print(f"| {t} | {st.mean(sb):.3f} ({min(sb):.3f}) | {st.mean(sa):.3f} ({min(sa):.3f}) | "
              f"{st.mean(nb) / 1e6:.2f} | {st.mean(na) / 1e6:.2f} | {st.mean(na) / st.mean(nb):.2f} |")  # fmt: skip
        for s, x, y, m, n in zip(seeds, sb, sa, nb, na, strict=True):
            if y < x - 0.005 or n > m:
                worse.append(f"{t} seed {s}: success {x:.3f} -> {y:.3f}, env steps {m:,} -> {n:,}")
    print()
    print(f"env steps in all: {total_b / 1e6:.2f} M before, {total_a / 1e6:.2f} M after")
    for w in worse:
        print(f"- {w}")


def main(argv: list[str]) -> int:
    if len(argv) == 3 and argv[0] == "family":
        family(Path(argv[1]), Path(argv[2]))
    elif len(argv) == 3 and argv[0] == "compare":
        compare(Path(argv[1]), Path(argv[2]))
    else:
        print(__doc__)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
