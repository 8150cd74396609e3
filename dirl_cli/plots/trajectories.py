"""Pictures of evaluated runs: each env kind's ``plot_run`` draws them (rooms: rollouts over
the map, coloured by path edge, in its own package; here: the gripper and block paths in 3-D
for Fetch), matplotlib with the Agg backend, no display needed."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dirl_cli.envdefs import GymnasiumEnvDef
from dirl_cli.errors import DirlError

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
    labels = [f"edge {k}: {run.record.edges[k].target}" for k in run.path_edges]
    if not labels:  # a method without a path of edges: one group of rollouts
        labels = [f"{run.record.method} rollouts"]
    ok = res.extra.get("satisfied")
    title = (
        f"{run.record.name}: success {res.rate:.3f} ({res.successes}/{res.episodes}); "
        f"{len(idx)} sample rollouts"
    )
    from dirl_cli.envs.registry import run_plotter

    plot = run_plotter(env)
    if plot is None:
        raise DirlError(f"--plot is not supported for `{env.kind}` environments yet")
    return plot(run, res, idx, labels, title, out, ok)


def plot_gymnasium_run(run: Any, res: Any, idx, labels, title, out: Path, ok) -> Path:
    """The sampled rollouts on the env file's ``plot:`` coordinates, declared regions drawn."""
    from dirl_cli.plots.gym_world import plot_run as plot_gym_run

    return plot_gym_run(run, res, idx, labels, title, out)


def check_plottable(run: Any) -> None:
    """A one-line DirlError when :func:`plot_run` could not draw this run (said before any
    rollout is drawn)."""
    from dirl_cli.envs.registry import run_plotter

    env = run.bound.task.env
    if isinstance(env, GymnasiumEnvDef):
        from dirl_cli.plots.gym_world import axes

        axes(env)
    elif run_plotter(env) is None:
        raise DirlError(f"--plot is not supported for `{env.kind}` environments yet")


def plot_fetch_run(run: Any, res: Any, idx, labels, title, out: Path, ok) -> Path:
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
