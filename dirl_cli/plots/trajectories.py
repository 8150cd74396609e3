"""Pictures of evaluated runs: rollouts over the rooms map coloured by path edge, or the
gripper and block paths in 3-D for Fetch (matplotlib, Agg backend, no display needed)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dirl_cli.envdefs import GymnasiumEnvDef, RoomsEnvDef
from dirl_cli.errors import DirlError
from dirl_cli.plots.rooms import (
    OBSTACLE_COLOR,
    REGION_COLOR,
    START_COLOR,
    Region,
    draw_rooms,
)
from dirl_cli.spec.ast import atoms

SAMPLES = 20
OFFSET = 0.3  # state units between the drawn lines of two edges (groups)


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


def plot_rooms_run(run: Any, res: Any, idx, labels, title, out: Path, ok) -> Path:
    """The sampled rollouts over the rooms map, coloured by edge, the path's targets marked."""
    env = run.bound.task.env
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


def plot_trajectories(
    envdef: RoomsEnvDef,
    trajectories: Sequence[np.ndarray],
    path: str | Path,
    edges: Sequence[Sequence[int] | np.ndarray] | None = None,
    colors: Sequence[Any] | None = None,
    labels: Sequence[str] | None = None,
    regions: Mapping[str, Region] | Iterable[tuple[str, Region]] | None = None,
    title: str | None = None,
) -> Path:
    """Save a PNG of trajectories drawn over the rooms layout.

    Args:
        envdef: The layout.
        trajectories: Each an array (T, 2) of states ``(s0, s1)``.
        path: Where to write the PNG (parent folders are created).
        edges: Optional, per trajectory, the edge index of each step: entry ``t`` colours
            the segment from state ``t`` to ``t + 1`` (length T - 1, or T with the last
            entry unused). Without it every trajectory is its own group.
        colors: A colour per group (edge index, or trajectory index without ``edges``);
            default: matplotlib's tab10/tab20 cycle.
        labels: A legend entry per group; no legend without it.
        regions: Labelled subgoal boxes, as in :func:`draw_rooms`.
        title: The figure title.

    Returns:
        The path written.
    """
    from matplotlib import colormaps
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    if edges is not None and len(edges) != len(trajectories):
        raise ValueError(f"{len(edges)} edge sequences for {len(trajectories)} trajectories")
    segments: list[np.ndarray] = []
    groups: list[np.ndarray] = []
    starts, ends = [], []
    for i, traj in enumerate(trajectories):
        xy = np.asarray(traj, dtype=np.float64).reshape(-1, 2)[:, ::-1]  # plot (s1, s0)
        if len(xy) == 0:
            continue
        starts.append(xy[0])
        ends.append(xy[-1])
        if len(xy) < 2:
            continue
        if edges is None:
            g = np.full(len(xy) - 1, i)
        else:
            g = np.asarray(edges[i], dtype=np.int64)
            if len(g) not in (len(xy) - 1, len(xy)):
                raise ValueError(
                    f"trajectory {i} has {len(xy)} states but {len(g)} edge indices"
                    f" (expected {len(xy) - 1} or {len(xy)})"
                )
            g = g[: len(xy) - 1]
        segments.append(np.stack([xy[:-1], xy[1:]], axis=1))
        groups.append(g)
    n_groups = max(
        [int(g.max()) + 1 for g in groups if len(g)] + [len(colors or ()), len(labels or ())]
    )
    if colors is None:
        cmap = colormaps["tab10" if n_groups <= 10 else "tab20"]
        colors = [cmap(k % cmap.N) for k in range(n_groups)]
    elif len(colors) < n_groups:
        raise ValueError(f"{len(colors)} colours for {n_groups} groups")

    fig = Figure(figsize=(6, 6), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    draw_rooms(ax, envdef, regions)
    if segments:
        seg = np.concatenate(segments)
        grp = np.concatenate(groups)
        # each group drawn slightly shifted (diagonally, 0.3 apart): edges that retrace one
        # corridor (there and back) show side by side instead of on top of each other
        if n_groups > 1:
            shift = (grp - (n_groups - 1) / 2) * OFFSET
            seg = seg + shift[:, None, None]
        # translucent lines: edges along the same corridor stay visible through each other
        ax.add_collection(
            LineCollection(
                seg, colors=[colors[k] for k in grp], linewidths=1.6, alpha=0.55, zorder=4
            )
        )
    if starts:
        p, q = np.asarray(starts), np.asarray(ends)
        ax.scatter(p[:, 0], p[:, 1], s=8, c="black", marker="o", zorder=6, label="_start")
        ax.scatter(q[:, 0], q[:, 1], s=14, c="black", marker="x", linewidths=1, zorder=6)
    if labels:
        _legend(ax, envdef, colors, labels, bool(regions))
    if title:
        ax.set_title(title)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, format="png", bbox_inches="tight")
    return out


def _legend(ax: Any, envdef: RoomsEnvDef, colors: Sequence[Any], labels: Sequence[str], regions: bool):
    """Every mark of the picture: a line per edge, the rollout start/end markers, the boxes."""
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=colors[k], lw=2) for k in range(len(labels))]
    handles += [
        Line2D([], [], color="black", marker="o", markersize=3, lw=0),
        Line2D([], [], color="black", marker="x", markersize=4, lw=0),
        Line2D([], [], color=START_COLOR, marker="s", markersize=6, lw=0, alpha=0.8),
    ]
    names = [*labels, "rollout start", "rollout end", "start box"]
    if envdef.obstacles:
        handles.append(Line2D([], [], color=OBSTACLE_COLOR, marker="s", markersize=6, lw=0))
        names.append("obstacle")
    if regions:
        handles.append(
            Line2D([], [], color=REGION_COLOR, marker="s", markersize=6, lw=0, markerfacecolor="none")
        )
        names.append("subgoal region (graph vertex)")
    ax.legend(handles, names, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
