"""The benchmark plots of a sweep (moved here from ``benchmarks/rooms.py``).

Per environment: ``curves-<env>.png``, one panel per task, mean success over seeds
(error bar: their standard deviation) against mean env steps at each budget, a line per
method; and ``sample-complexity-<env>.png``, the env steps needed to reach success >= z
(the smallest budget that does, per seed, averaged over the seeds that reach it)
against the number of edges of the task's abstract graph. Failed jobs count as success 0;
pending ones are left out. Built on the Agg canvas (no pyplot, nothing global touched).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

THRESHOLDS = (0.7, 0.8, 0.9)


def _num(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return 0.0


def file_part(text: str) -> str:
    """``text`` as part of a file name: letters, digits, ``_``, ``-`` and inner dots kept,
    every other character (``/``, ``..`` included) replaced, so a value read from a table
    never names a file outside the folder a plot is written to."""
    import re

    safe = re.sub(r"[^A-Za-z0-9_.-]", "_", str(text))[:80].strip(".")
    return re.sub(r"\.{2,}", "_", safe) or "_"


def new_figure(size: tuple[float, float]):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size)
    FigureCanvasAgg(fig)
    return fig


def write_plots(
    rows: list[dict[str, Any]], out: Path, thresholds: Iterable[float] = THRESHOLDS
) -> list[Path]:
    """Write the plots of ``rows`` into ``out``; returns the files written."""
    rows = [r for r in rows if r.get("status") != "pending"]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for env in sorted({r["env"] for r in rows}):
        env_rows = [r for r in rows if r["env"] == env]
        written.append(_curves(env, env_rows, out))
        written.append(_sample_complexity(env, env_rows, out, tuple(thresholds)))
    return written


def _curves(env: str, rows: list[dict[str, Any]], out: Path) -> Path:
    tasks = sorted({r["task"] for r in rows})
    methods = sorted({r["method"] for r in rows})
    fig = new_figure((4 * len(tasks), 3.2))
    axes = fig.subplots(1, len(tasks), squeeze=False)[0]
    for ax, task in zip(axes, tasks, strict=True):
        for method in methods:
            rs = [r for r in rows if r["task"] == task and r["method"] == method]
            xs, ys, es = [], [], []
            for b in sorted({int(r["budget"]) for r in rs}):
                pts = [r for r in rs if int(r["budget"]) == b]
                xs.append(np.mean([_num(r["env_steps"]) for r in pts]))
                ys.append(np.mean([_num(r["success"]) for r in pts]))
                es.append(np.std([_num(r["success"]) for r in pts]))
            if xs:
                ax.errorbar(xs, ys, yerr=es, marker="o", capsize=3, label=method)
        ax.set_title(task)
        ax.set_xlabel("env steps (all counted)")
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
        if len(methods) > 1:
            ax.legend(fontsize=8)
    axes[0].set_ylabel("success (eval rollouts)")
    fig.tight_layout()
    path = out / f"curves-{file_part(env)}.png"
    fig.savefig(path, dpi=110)
    return path


def _sample_complexity(
    env: str, rows: list[dict[str, Any]], out: Path, thresholds: tuple[float, ...]
) -> Path:
    fig = new_figure((4.5, 3.5))
    ax = fig.add_subplot()
    methods = sorted({r["method"] for r in rows})
    for method in methods:
        for z in thresholds:
            pts = []
            for task in sorted({r["task"] for r in rows}):
                rs = [r for r in rows if r["task"] == task and r["method"] == method]
                per_seed = []
                for seed in sorted({int(r["seed"]) for r in rs}):
                    ok = sorted(
                        (int(r["budget"]), _num(r["env_steps"]))
                        for r in rs
                        if int(r["seed"]) == seed and _num(r["success"]) >= z
                    )
                    if ok:
                        per_seed.append(ok[0][1])
                if per_seed:
                    pts.append((int(rs[0]["edges"]), float(np.mean(per_seed))))
            if pts:
                pts.sort()
                label = f"success >= {z}" + (f" ({method})" if len(methods) > 1 else "")
                ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="o", label=label)
    ax.set_xlabel("edges in the abstract graph")
    ax.set_ylabel("env steps")
    ax.set_title(f"sample complexity, {env}")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = out / f"sample-complexity-{file_part(env)}.png"
    fig.savefig(path, dpi=110)
    return path
