"""The tidy results table of a sweep (``OUT/results.csv``) and its Markdown summary.

One row per job, the columns :data:`FIELDS`: the job (task, method, seed, budget), what it
cost (env_steps: every step simulated in training, estimates included; wall, train_wall_s,
eval_wall_s in seconds; with an edge store, trained_env_steps: those the run trained itself,
and reused_edges: the edges it reused, empty for a method without a store), what it achieved (success on ``episodes`` fresh evaluation rollouts
judged by the spec's monitor, with its 95% Wilson interval ci95_low/ci95_high), its
``status`` (``ok``, ``no-path``, ``refused`` (the method cannot run the task; ``error``
says why), ``crashed``, or ``pending`` while not run) and its ``run_dir``. Then env, edges
(of the abstract graph), path and error. Rows that have no success (no-path, refused,
crashed, pending) leave success and the interval empty.
"""

from __future__ import annotations

import csv
import io
import statistics as st
from collections import defaultdict
from pathlib import Path
from typing import Any

from dirl_cli.core.registry import DEFAULT_METHOD
from dirl_cli.run import checkpoint as ck

FIELDS = [
    "task",
    "method",
    "seed",
    "budget",
    "env_steps",
    "success",
    "ci95_low",
    "ci95_high",
    "episodes",
    "wall",
    "status",
    "run_dir",
    "env",
    "edges",
    "train_wall_s",
    "eval_wall_s",
    "path",
    "error",
    "trained_env_steps",
    "reused_edges",
]


def write_csv(path: Path, rows: list[dict[str, Any]], fields: list[str] = FIELDS) -> None:
    """Write the whole table atomically (readers never see half a file); a missing value is
    an empty cell, keys outside ``fields`` are left out."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=fields, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: r.get(k, "") for k in fields})
    ck.atomic_write_text(Path(path), buf.getvalue())


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def _f(v: Any) -> float | None:
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def summary_markdown(rows: list[dict[str, Any]]) -> str:
    """Per task and method at its largest budget: success mean (min), env steps, wall; then
    the learning curve over budgets. Rows without a success count as 0 (a failed job)."""
    by: dict[tuple[str, str, int], list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        if r.get("status") != "pending":
            by[(r["task"], r.get("method", DEFAULT_METHOD), int(r["budget"]))].append(r)
    keys = sorted({(t, m) for t, m, _ in by}, key=lambda tm: (tm[0].split("/")[0], tm))
    out = [
        "| task | method | edges | k (episodes/edge cap) | seeds | success mean (min) | "
        "env steps mean | train wall median | eval episodes | not ok |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for t, m in keys:
        k = max(b for tt, mm, b in by if (tt, mm) == (t, m))
        rs = by[(t, m, k)]
        succ = [_f(r["success"]) or 0.0 for r in rs]
        steps = [_f(r["env_steps"]) or 0.0 for r in rs]
        wall = [_f(r["train_wall_s"]) or 0.0 for r in rs]
        bad = sum(r["status"] != "ok" for r in rs)
        out.append(
            f"| {t} | {m} | {rs[0]['edges']} | {k} | {len(rs)} | {st.mean(succ):.3f} "
            f"({min(succ):.3f}) | {st.mean(steps) / 1e6:.2f} M | {st.median(wall):.1f} s | "
            f"{max(int(_f(r['episodes']) or 0) for r in rs)} | {bad} |"
        )
    out += [
        "",
        "Learning curves (mean success over seeds at each budget k; env steps in millions):",
        "",
    ]
    for t, m in keys:
        cells = []
        for k in sorted(b for tt, mm, b in by if (tt, mm) == (t, m)):
            rs = by[(t, m, k)]
            cells.append(
                f"k={k}: {st.mean(_f(r['success']) or 0.0 for r in rs):.2f} @ "
                f"{st.mean(_f(r['env_steps']) or 0.0 for r in rs) / 1e6:.2f}M"
            )
        out.append(f"- {t} ({m}): " + "; ".join(cells))
    return "\n".join(out) + "\n"
