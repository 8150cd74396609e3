"""The rooms map: walls, obstacle, start and subgoal boxes, and evaluated rollouts over it
(matplotlib, imported lazily).

Drawn like the paper's figures: the column coordinate ``s1`` runs to the right and the
row coordinate ``s0`` runs up, so room (0, 0) is at the bottom left. Walls are grey,
obstacle boxes red, the start box blue. No pyplot: figures are built on the Agg canvas
directly, so nothing global (backend, current figure) is touched.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dirl_cli.envs.rooms.envdef import RoomsEnvDef
from dirl_cli.spec.ast import atoms

WALL_COLOR = "#7f7f7f"
OBSTACLE_COLOR = "#d62728"
START_COLOR = "#1f77b4"
REGION_COLOR = "#2ca02c"
OFFSET = 0.3  # state units between the drawn lines of two edges (groups)

Region = Sequence[int] | Sequence[Sequence[float]]
"""A room ``(r, c)`` (its centre box) or a box ``((low0, low1), (high0, high1))``."""


def _rect(ax: Any, low: np.ndarray, high: np.ndarray, **kw: Any) -> Any:
    """A rectangle given in state coordinates (s0 up, s1 right)."""
    from matplotlib.patches import Rectangle

    patch = Rectangle((low[1], low[0]), high[1] - low[1], high[0] - low[0], **kw)
    ax.add_patch(patch)
    return patch


def _region_box(world: Any, region: Region) -> tuple[np.ndarray, np.ndarray]:
    arr = np.asarray(region, dtype=np.float64)
    if arr.shape == (2,):
        return world.centre_box((int(arr[0]), int(arr[1])))
    if arr.shape == (2, 2):
        return arr[0], arr[1]
    raise ValueError(f"a region is a room (r, c) or a box ((lo0, lo1), (hi0, hi1)), got {region!r}")


def draw_rooms(
    ax: Any,
    envdef: RoomsEnvDef,
    regions: Mapping[str, Region] | Iterable[tuple[str, Region]] | None = None,
) -> None:
    """Draw the rooms layout on a matplotlib ``Axes``.

    Args:
        ax: The axes to draw on.
        envdef: The layout: walls, open doors, obstacle boxes (red), the start box (blue).
        regions: Optional labelled subgoal boxes, ``{label: region}`` or ``(label, region)``
            pairs, each region a room (its centre box) or an explicit box.
    """
    from dirl_cli.envs.rooms.sim import RoomsWorld

    world = RoomsWorld(envdef)
    w = world.wall
    # Walls: the whole grid plus an outer frame, then the free space cut out of it.
    _rect(ax, world.low - w, world.high + w, facecolor=WALL_COLOR, edgecolor="none", zorder=0)
    for room in world.rooms():
        _rect(ax, *world.room_box(room), facecolor="white", edgecolor="none", zorder=1)
    for a, b, is_open in world.doors():
        if is_open:
            _rect(ax, *world.door_box(a, b), facecolor="white", edgecolor="none", zorder=1)
    for room in envdef.obstacles:
        _rect(ax, *world.centre_box(room), facecolor=OBSTACLE_COLOR, alpha=0.8, zorder=2)
    _rect(ax, world.start_low, world.start_high, facecolor=START_COLOR, alpha=0.8, zorder=2)
    items = regions.items() if isinstance(regions, Mapping) else (regions or ())
    for label, region in items:
        low, high = _region_box(world, region)
        _rect(ax, low, high, facecolor="none", edgecolor=REGION_COLOR, linewidth=1.5, zorder=3)
        ax.annotate(
            str(label),
            ((low[1] + high[1]) / 2, high[0]),
            xytext=(0, 2),
            textcoords="offset points",
            ha="center",
            va="bottom",
            fontsize=8,
            color=REGION_COLOR,
            zorder=5,
        )
    ax.set_xlim(world.low[1] - w, world.high[1] + w)
    ax.set_ylim(world.low[0] - w, world.high[0] + w)
    ax.set_aspect("equal")
    ax.set_xlabel("s1 (column)")
    ax.set_ylabel("s0 (row)")


def plot_rooms(envdef: RoomsEnvDef, marks: Any, out: Path, title: str) -> Path:
    """``dirl show --plot``: the floor plan, the task's regions labelled by graph vertex."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    regions = (
        [(" ".join(labels), room) for room, labels in sorted(marks.reach.items())] if marks else []
    )
    fig = Figure(figsize=(6, 6), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    draw_rooms(ax, envdef, regions)
    ax.set_title(title, fontsize=9)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, bbox_inches="tight")
    return out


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


def _legend(
    ax: Any, envdef: RoomsEnvDef, colors: Sequence[Any], labels: Sequence[str], regions: bool
):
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
            Line2D(
                [], [], color=REGION_COLOR, marker="s", markersize=6, lw=0, markerfacecolor="none"
            )
        )
        names.append("subgoal region (graph vertex)")
    ax.legend(handles, names, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
