"""Markdown tables from a benchmark results.csv (rooms.py / fetch.py output).

    python benchmarks/summarize.py benchmarks/out/rooms/results.csv
"""

from __future__ import annotations

import csv
import statistics as st
import sys
from collections import defaultdict


def main(path: str) -> None:
    rows = list(csv.DictReader(open(path)))
    by = defaultdict(list)
    for r in rows:
        by[(r["task"], int(r["budget"]))].append(r)
    tasks = sorted({r["task"] for r in rows}, key=lambda t: (t.split("/")[0], t))
    print("| task | edges | k (episodes/edge cap) | seeds | success mean (min) | env steps mean | train wall median | eval episodes |")
    print("|---|---|---|---|---|---|---|---|")
    for t in tasks:
        ks = sorted(k for (tt, k) in by if tt == t)
        k = ks[-1]
        rs = by[(t, k)]
        succ = [float(r["success"]) for r in rs]
        steps = [float(r["env_steps"]) for r in rs]
        wall = [float(r["train_wall_s"]) for r in rs]
        print(f"| {t} | {rs[0]['edges']} | {k} | {len(rs)} | {st.mean(succ):.3f} ({min(succ):.3f}) | "
              f"{st.mean(steps) / 1e6:.2f} M | {st.median(wall):.1f} s | {rs[0]['episodes']} |")
    print()
    print("Learning curves (mean success over seeds at each budget k; env steps in millions):")
    print()
    for t in tasks:
        ks = sorted(k for (tt, k) in by if tt == t)
        cells = []
        for k in ks:
            rs = by[(t, k)]
            cells.append(f"k={k}: {st.mean(float(r['success']) for r in rs):.2f} @ "
                         f"{st.mean(float(r['env_steps']) for r in rs) / 1e6:.2f}M")
        print(f"- {t}: " + "; ".join(cells))


if __name__ == "__main__":
    main(sys.argv[1])
