"""``dirl compare``'s table and plots: every method's learning curve on the same axes.

``OUT/curves.csv`` has one row per curve point of every run (:data:`CURVE_FIELDS`):
``kind`` is ``curve`` for a row of the run's ``curve.jsonl`` (SPECTRL, TLTL: the current
policy every ``eval_every`` iterations on fresh rollouts of H steps; DiRL: its path policy
when the search ends) and ``final`` for the sweep's evaluation of the returned policy
(the task's ``eval.episodes`` fresh rollouts at its eval horizon, the same for every
method). Success is always judged by the spec's Boolean monitor.

``compare-<env>.png`` (Figure 3's layout): one panel per task, success against env steps.
A method with one run per seed (the baselines) is a line, the mean over seeds of its
``curve`` rows, each run's curve starting at (0, 0) and read as a step function, cut at
the shortest run's last point, with a +-1 std band. DiRL (several budgets k) is points:
the mean env steps and mean ``final`` success over seeds at each k, error bars +-1 std.
"""

from __future__ import annotations

import csv
import json
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

CURVES = "curves.csv"
CURVE_FIELDS = [
    "task",
    "method",
    "seed",
    "budget",
    "kind",
    "env_steps",
    "success",
    "ci95_low",
    "ci95_high",
    "episodes",
    "wall_s",
    "env",
    "run_dir",
]


def curve_rows(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The tidy curve table of a sweep's result rows (pending and crashed jobs left out)."""
    out: list[dict[str, Any]] = []
    for r in results:
        if r.get("status") not in ("ok", "no-path"):
            continue
        base = {k: r[k] for k in ("task", "method", "seed", "budget", "env", "run_dir")}
        path = Path(r["run_dir"]) / "curve.jsonl"
        lines = path.read_text(encoding="utf-8").splitlines() if path.is_file() else []
        for line in lines:
            p = json.loads(line)
            if p.get("success") is None:  # a row without a measured success
                continue
            lo, hi = p.get("ci95") or ("", "")
            out.append(
                base
                | {
                    "kind": "curve",
                    "env_steps": p["env_steps"],
                    "success": p["success"],
                    "ci95_low": lo,
                    "ci95_high": hi,
                    "episodes": p["episodes"],
                    "wall_s": p["wall_s"],
                }
            )
        ok = r["status"] == "ok"
        out.append(
            base
            | {
                "kind": "final",
                "env_steps": r["env_steps"],
                "success": r["success"] if ok else 0.0,
                "ci95_low": r["ci95_low"] if ok else "",
                "ci95_high": r["ci95_high"] if ok else "",
                "episodes": r["episodes"],
                "wall_s": r["train_wall_s"],
            }
        )
    return out


def write_curves(path: Path, rows: list[dict[str, Any]]) -> None:
    from dirl_cli.sweep.results import write_csv

    write_csv(path, rows, CURVE_FIELDS)


def read_curves(path: Path) -> list[dict[str, str]]:
    from dirl_cli.errors import DirlError

    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
    except OSError as e:
        raise DirlError(f"{path}: cannot read the curve table ({e.strerror})") from None
    if rows and not set(CURVE_FIELDS) <= set(rows[0]):
        missing = sorted(set(CURVE_FIELDS) - set(rows[0]))
        raise DirlError(f"{path}: not a `dirl compare` curve table (no column {missing[0]!r})")
    return rows


def mean_curve(runs: list[list[tuple[float, float]]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x, mean, std) over runs, each a list of (env_steps, success) read as a step function
    from (0, 0), on the union of their x up to the shortest run's last x."""
    runs = [sorted([(0.0, 0.0), *r]) for r in runs if r]
    end = min(r[-1][0] for r in runs)
    xs = np.unique(np.concatenate([[x for x, _ in r if x <= end] for r in runs]))
    ys = []
    for r in runs:
        rx = np.array([x for x, _ in r])
        ry = np.array([y for _, y in r])
        ys.append(ry[np.searchsorted(rx, xs, side="right") - 1])
    y = np.array(ys)
    return xs, y.mean(axis=0), y.std(axis=0)


def _num(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return 0.0


def write_compare_plots(rows: list[dict[str, Any]], out: Path) -> list[Path]:
    """``compare-<env>.png`` per env (see the module docstring); returns the files."""
    from dirl_cli.sweep.plots import _figure

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for env in sorted({r["env"] for r in rows}):
        env_rows = [r for r in rows if r["env"] == env]
        tasks = sorted({r["task"] for r in env_rows}, key=lambda t: (len(t), t))
        methods = sorted({r["method"] for r in env_rows})
        fig = _figure((3.6 * len(tasks), 3.2))
        axes = fig.subplots(1, len(tasks), squeeze=False)[0]
        colours = {m: f"C{i}" for i, m in enumerate(methods)}
        for ax, task in zip(axes, tasks, strict=True):
            for method in methods:
                rs = [r for r in env_rows if r["task"] == task and r["method"] == method]
                _draw(ax, method, rs, colours[method])
            ax.set_title(task)
            ax.set_xlabel("env steps")
            ax.set_ylim(-0.05, 1.05)
            ax.grid(alpha=0.3)
        axes[0].set_ylabel("success (fresh rollouts)")
        axes[0].legend(fontsize=8, loc="lower right")
        fig.tight_layout()
        path = out / f"compare-{env}.png"
        fig.savefig(path, dpi=110)
        written.append(path)
    return written


def _draw(ax, method: str, rs: list[dict[str, Any]], colour: str) -> None:
    budgets = sorted({int(_num(r["budget"])) for r in rs})
    finals = [r for r in rs if r["kind"] == "final"]
    per_run: dict[tuple[int, int], list[tuple[float, float]]] = defaultdict(list)
    for r in rs:
        if r["kind"] == "curve":
            per_run[(int(_num(r["budget"])), int(_num(r["seed"])))].append(
                (_num(r["env_steps"]), _num(r["success"]))
            )
    one_run_per_seed = len(budgets) == 1 and all(len(v) > 1 for v in per_run.values())
    if one_run_per_seed and per_run:
        xs, mean, std = mean_curve(list(per_run.values()))
        n = len(per_run)
        ax.plot(xs, mean, color=colour, label=f"{method} ({n} seed{'s' if n > 1 else ''})")
        lo, hi = np.maximum(mean - std, 0.0), np.minimum(mean + std, 1.0)
        ax.fill_between(xs, lo, hi, color=colour, alpha=0.2)
        return
    xs, ys, es = [], [], []
    for b in budgets:
        pts = [r for r in finals if int(_num(r["budget"])) == b]
        if pts:
            xs.append(np.mean([_num(r["env_steps"]) for r in pts]))
            ys.append(np.mean([_num(r["success"]) for r in pts]))
            es.append(np.std([_num(r["success"]) for r in pts]))
    if xs:
        ax.errorbar(xs, ys, yerr=es, marker="o", capsize=3, color=colour, label=f"{method} (k)")
