"""Compare two rooms.py grids run with one of ARS's early-stopping rules on and off (giving
up on hopeless edges, stopping plateaued ones): success, env steps, paths, and the edges
each rule ended (which, after how many of their iterations, at what estimate).

    python benchmarks/rooms.py --tasks ... --budgets 30000 --out ON
    python benchmarks/rooms.py --tasks ... --budgets 30000 --out OFF --learner giveup_window=null
    python benchmarks/compare_runs.py ON OFF

(rooms.py now runs on `dirl sweep`: the OFF grid is a task file per task with the rule's
setting null, e.g. `train.ars.plateau_window: null`.)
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
        same = sum(
            x["path"] == y["path"] and x["status"] == y["status"] for x, y in zip(a, b, strict=True)
        )
        same_all &= same == len(a) == len(b)
        sa, sb = ([float(x["success"]) for x in rs] for rs in (a, b))
        ea, eb = (st.mean(float(x["env_steps"]) for x in rs) for rs in (a, b))
        print(f"| {t} | {st.mean(sa):.3f} ({min(sa):.3f}) | {st.mean(sb):.3f} ({min(sb):.3f}) "
              f"| {ea / 1e6:.2f} M | {eb / 1e6:.2f} M | {ea / eb:.2f} | {same}/{len(a)} |")  # fmt: skip
    differ = [k for k in ra if k not in rb or ra[k]["success"] != rb[k]["success"]]
    print(f"\nall paths equal: {same_all}; runs whose eval success differs: {differ or 'none'}")
    cut: dict[str, list[str]] = {"gave_up": [], "plateaued": []}
    for man_path in sorted(on.glob("runs/*/manifest.json")):
        run = man_path.parent
        edges = json.loads(man_path.read_text())["edges"]
        other = json.loads((off / "runs" / run.name / "manifest.json").read_text())["edges"]
        if set(edges) != set(other):
            print(f"{run.name}: other edges trained: {sorted(set(edges) ^ set(other))}")
        for key, rec in edges.items():
            rows = log_rows(run, rec)
            was = other.get(key, {})
            rule = next((r for r in cut if rows[-1].get(r)), None)
            if rule is not None:
                its = rows[-1]["iterations"]
                cut[rule].append(
                    f"{run.name} {key} at {len(rows)}/{its} ({len(rows) / its:.2f} of the budget; "
                    f"off: {was.get('iterations')}), estimate {rec['estimate']:.3f} "
                    f"(off {was.get('estimate', float('nan')):.3f}), env steps "
                    f"{rec['env_steps'] / 1e3:.0f}k (off {was.get('env_steps', 0) / 1e3:.0f}k)"
                )
            elif was.get("estimate") != rec["estimate"]:
                upstream = [
                    e for e in rec["start_path"] if log_rows(run, edges[e])[-1].get("plateaued")
                ]
                why = (
                    f" (its start states differ: {', '.join(upstream)} was cut)" if upstream else ""
                )
                print(f"{run.name} {key}: not cut, yet its estimate differs: {rec['estimate']:.3f} "
                      f"against {was.get('estimate')}, {rec['iterations']} iterations against "
                      f"{was.get('iterations')}{why}")  # fmt: skip
    for rule, lines in cut.items():
        print(f"edges {rule.replace('_', ' ')}: {len(lines)}")
        for line in lines:
            print(f"- {line}")
    for k in sorted(ra):
        if k in rb and ra[k]["success"] != rb[k]["success"]:
            a, b = ra[k], rb[k]
            print(f"{k[0]} seed {k[1]}: success {float(a['success']):.3f} "
                  f"[{float(a['ci95_low']):.3f}, {float(a['ci95_high']):.3f}] against "
                  f"{float(b['success']):.3f} [{float(b['ci95_low']):.3f}, {float(b['ci95_high']):.3f}], "
                  f"env steps {int(a['env_steps']) / 1e6:.2f} M against "
                  f"{int(b['env_steps']) / 1e6:.2f} M, path {a['path']} against {b['path']}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]), Path(sys.argv[2])))
