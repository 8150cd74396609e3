"""Compare two rooms.py grids run with ARS's give-up on and off: success, env steps, paths,
and the edges given up (which, after how many of their iterations).

    python benchmarks/rooms.py --tasks ... --budgets 30000 --out ON
    python benchmarks/rooms.py --tasks ... --budgets 30000 --out OFF --learner giveup_window=null
    python benchmarks/compare_runs.py ON OFF
"""

from __future__ import annotations

import csv
import json
import statistics as st
import sys
from pathlib import Path


def results(out: Path) -> dict[tuple[str, str], dict]:
    with open(out / "results.csv") as f:
        return {(r["task"], r["seed"]): r for r in csv.DictReader(f)}


def log_rows(run: Path, rec: dict) -> list[dict]:
    return [json.loads(line) for line in (run / rec["log"]).read_text().splitlines()]


def main(on: Path, off: Path) -> int:
    ra, rb = results(on), results(off)
    tasks = sorted({k[0] for k in ra}, key=lambda t: (t.split("/")[0], t))
    print("| task | success on (min) | success off (min) | env steps on | env steps off | ratio "
          "| paths equal |\n|---|---|---|---|---|---|---|")  # fmt: skip
    same_all = True
    for t in tasks:
        a = [ra[k] for k in sorted(ra) if k[0] == t]
        b = [rb[k] for k in sorted(rb) if k[0] == t]
        same = sum(x["path"] == y["path"] and x["status"] == y["status"] for x, y in zip(a, b, strict=True))
        same_all &= same == len(a) == len(b)
        sa, sb = ([float(x["success"]) for x in rs] for rs in (a, b))
        ea, eb = (st.mean(float(x["env_steps"]) for x in rs) for rs in (a, b))
        print(f"| {t} | {st.mean(sa):.3f} ({min(sa):.3f}) | {st.mean(sb):.3f} ({min(sb):.3f}) "
              f"| {ea / 1e6:.2f} M | {eb / 1e6:.2f} M | {ea / eb:.2f} | {same}/{len(a)} |")  # fmt: skip
    differ = [k for k in ra if k not in rb or ra[k]["success"] != rb[k]["success"]]
    print(f"\nall paths equal: {same_all}; runs whose eval success differs: {differ or 'none'}")
    cut = []
    for man_path in sorted(on.glob("runs/*/manifest.json")):
        run = man_path.parent
        edges = json.loads(man_path.read_text())["edges"]
        other = json.loads((off / "runs" / run.name / "manifest.json").read_text())["edges"]
        if set(edges) != set(other):
            print(f"{run.name}: other edges trained: {sorted(set(edges) ^ set(other))}")
        for key, rec in edges.items():
            rows = log_rows(run, rec)
            if rows[-1].get("gave_up"):
                cut.append(f"{run.name} {key} at {len(rows)}/{rows[-1]['iterations']}")
                if other.get(key, {}).get("estimate") != rec["estimate"]:
                    print(f"{run.name} {key}: estimate {rec['estimate']} against "
                          f"{other.get(key, {}).get('estimate')} without giving up")  # fmt: skip
            elif other.get(key, {}).get("estimate") != rec["estimate"]:
                print(f"{run.name} {key}: not given up, yet its estimate differs")
    print(f"edges given up: {len(cut)}")
    for line in cut:
        print(f"- {line}")
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]), Path(sys.argv[2])))
