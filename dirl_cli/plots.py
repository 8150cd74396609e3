"""Pictures of evaluated runs: rollouts over the rooms map coloured by path edge, or the
gripper and block paths in 3-D for Fetch (matplotlib, Agg backend, no display needed)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dirl_cli.envdefs import FetchEnvDef, RoomsEnvDef
from dirl_cli.errors import DirlError
from dirl_cli.spec.ast import atoms

SAMPLES = 20


def _pick(res, k: int, rng: np.random.Generator) -> np.ndarray:
    n = res.episodes
    return np.sort(rng.choice(n, size=min(k, n), replace=False))


def plot_run(run: Any, res: Any, out: Path, samples: int = SAMPLES) -> Path:
    env = run.bound.task.env
    if res.trajectories is None:
        raise DirlError("internal: evaluation kept no trajectories to plot")
    rng = np.random.default_rng(0)
    idx = _pick(res, samples, rng)
    labels = [f"edge {k}: {run.manifest['edges'][k]['target']}" for k in run.path_edges]
    ok = res.extra.get("satisfied")
    title = (
        f"{run.manifest['name']}: success {res.rate:.3f} ({res.successes}/{res.episodes}); "
        f"{len(idx)} sample rollouts"
    )
    if isinstance(env, RoomsEnvDef):
        from dirl_cli.plotting import plot_trajectories

        trajs, edges = [], []
        for i in idx:
            L = int(res.lengths[i]) + 1
            trajs.append(res.trajectories[i, :L, :2])
            edges.append(np.minimum(res.stages[i, : L - 1], len(labels) - 1))
        regions = []
        for j, v in enumerate(run.path[1:], start=1):
            for a in atoms(run.graph.region(v)):
                if a.name == "reach" and len(a.args) == 2:
                    regions.append((f"u{v}" if j else "", (int(a.args[0]), int(a.args[1]))))
        plot_trajectories(env, trajs, out, edges=edges, labels=labels, regions=regions, title=title)
        return out
    if isinstance(env, FetchEnvDef):
        return _plot_fetch(res, idx, labels, title, out, ok)
    raise DirlError(f"--plot is not supported for `{env.kind}` environments yet")


def _plot_fetch(res, idx, labels, title, out: Path, ok) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 6))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    cmap = [f"C{i}" for i in range(10)]
    for i in idx:
        L = int(res.lengths[i]) + 1
        grip = res.trajectories[i, :L, 0:3]
        obj = res.trajectories[i, :L, 3:6]
        st = res.stages[i, :L]
        for t in range(L - 1):
            ax.plot(
                grip[t : t + 2, 0],
                grip[t : t + 2, 1],
                grip[t : t + 2, 2],
                color=cmap[min(int(st[t]), len(labels) - 1) % 10],
                linewidth=1,
            )
        ax.plot(obj[:, 0], obj[:, 1], obj[:, 2], color="k", linewidth=0.8, linestyle="--")
        ax.scatter(*obj[-1], color="g" if ok is not None and ok[i] else "r", s=12)
    for j, lab in enumerate(labels):
        ax.plot([], [], [], color=cmap[j % 10], label=lab)
    ax.plot([], [], [], color="k", linestyle="--", label="block")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    return out
