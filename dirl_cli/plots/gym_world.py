"""Pictures of gymnasium worlds on two observation coordinates (the env file's ``plot:``).

``plot: {x: x, y: y}`` names the coordinates (names from ``observation:``, or positions).
Trajectories are drawn on them, coloured by path edge; the regions of declared atoms
(``atoms:``) that are balls, boxes or half-spaces over those two coordinates are drawn too (a
box over one of them as a band; a half-space clipped to the drawn range, which covers the
start states, the trajectories and every region's boundary). Without ``plot:`` there is nothing to draw on, which
:func:`axes` says in one line before anything is rolled out.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dirl_cli.core.errors import DirlError
from dirl_cli.envs.defs import GymnasiumEnvDef


def axes(envdef: GymnasiumEnvDef) -> tuple[int, int, list[str]]:
    """(x position, y position, coordinate names), or a DirlError saying how to get them."""
    if envdef.plot is None:
        raise DirlError(
            f"--plot draws a gymnasium world on two observation coordinates: add "
            f"`plot: {{x: DIM, y: DIM}}` (names or positions) to the env file of "
            f"`{envdef.name}` (docs/environments.md)"
        )
    from dirl_cli.envs.gymnasium_env import observation_names
    from dirl_cli.envs.wrappers import YamlProblem, dim_index

    names = observation_names(envdef)
    try:
        ix = dim_index(envdef.plot["x"], names, len(names))
        iy = dim_index(envdef.plot["y"], names, len(names))
    except YamlProblem as e:
        raise DirlError(f"environment `{envdef.name}`: `plot`: {e.message}") from None
    return ix, iy, names


def _regions(envdef: GymnasiumEnvDef, names: list[str], atoms: Iterable[Any], ix: int, iy: int):
    from dirl_cli.predicates.declarative import shapes

    out = []
    seen = set()
    for a in atoms:
        if (a.name, a.args) in seen:
            continue
        seen.add((a.name, a.args))
        label = f"{a.name}({', '.join(str(x) for x in a.args)})" if a.args else a.name
        for sh in shapes(envdef.atoms, names, a.name, a.args):
            kind, dims = sh[0], list(sh[1])
            if kind == "ball" and dims == [ix, iy]:
                out.append((label, "ball", sh[2], sh[3]))
            elif kind == "box" and set(dims) <= {ix, iy}:
                lo = [-np.inf, -np.inf]
                hi = [np.inf, np.inf]
                for d, low, high in zip(dims, sh[2], sh[3], strict=True):
                    k = 0 if d == ix else 1
                    lo[k], hi[k] = low, high
                out.append((label, "box", lo, hi))
            elif kind == "halfspace" and set(dims) <= {ix, iy}:
                normal = [0.0, 0.0]
                for d, w in zip(dims, sh[2], strict=True):
                    normal[0 if d == ix else 1] += float(w)
                if any(normal):
                    out.append((label, "halfspace", normal, float(sh[3])))
    return out


def clip_halfplane(
    limits: tuple[tuple[float, float], tuple[float, float]], normal: Sequence[float], offset: float
) -> np.ndarray:
    """The corners of the drawn rectangle ``limits`` cut to ``normal . p >= offset``
    (Sutherland-Hodgman against one line); an empty (0, 2) array when none of it is."""
    (x0, x1), (y0, y1) = limits
    poly = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    n = np.asarray(normal, dtype=float)
    out = []
    for i, p in enumerate(poly):
        q = poly[(i + 1) % len(poly)]
        fp, fq = float(n @ p) - offset, float(n @ q) - offset
        if fp >= 0:
            out.append(p)
        if (fp > 0 and fq < 0) or (fp < 0 and fq > 0):  # a corner on the line is kept once
            t = fp / (fp - fq)
            out.append((p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])))
    return np.asarray(out, dtype=float).reshape(-1, 2)


def _draw(ax, regions, limits) -> None:
    from matplotlib.patches import Circle, Polygon, Rectangle

    (x0, x1), (y0, y1) = limits
    for label, kind, a, b in regions:
        if kind == "halfspace":
            corners = clip_halfplane(limits, a, b)
            if len(corners) >= 3:
                ax.add_patch(Polygon(corners, closed=True, facecolor="#2ca02c", alpha=0.15,
                                     edgecolor="#2ca02c", hatch="//"))  # fmt: skip
                cx, cy = corners.mean(axis=0)
                ax.annotate(label, (cx, cy), fontsize=7, ha="center")
        elif kind == "ball":
            ax.add_patch(Circle(tuple(a), b, color="#2ca02c", alpha=0.25))
            ax.annotate(label, tuple(a), fontsize=7, ha="center", va="center")
        else:
            lo = [max(a[0], x0), max(a[1], y0)]
            hi = [min(b[0], x1), min(b[1], y1)]
            ax.add_patch(
                Rectangle(tuple(lo), hi[0] - lo[0], hi[1] - lo[1], color="#2ca02c", alpha=0.2)
            )
            ax.annotate(label, ((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2), fontsize=7, ha="center")


def wall_boxes(
    envdef: GymnasiumEnvDef, ix: int, iy: int
) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """The env file's walls (``walls:``) as boxes on the plot's coordinates; none when they
    stand on other coordinates. A file that declares no walls is drawn with its env's own
    maze (a ``maze_map`` in its kwargs or its registered id's, as ``walls: {maze: env}``
    reads it) when it has one: for the picture only, nothing else about the world changes."""
    import dataclasses

    from dirl_cli.core.errors import DirlError
    from dirl_cli.envs.gymnasium_env import observation_names, walls_of

    if envdef.walls is None:
        names = observation_names(envdef)
        if max(ix, iy) >= len(names):
            return []
        maze = {"dims": [names[ix], names[iy]], "maze": "env"}
        try:
            grid = walls_of(dataclasses.replace(envdef, walls=maze))
        except DirlError:  # no maze_map to draw
            return []
    else:
        grid = walls_of(envdef)
    if grid is None or set(grid.dims) != {ix, iy}:
        return []
    boxes = grid.wall_boxes()
    if grid.dims == (iy, ix):  # drawn with the axes the other way round
        boxes = [((a[1], a[0]), (b[1], b[0])) for a, b in boxes]
    return boxes


def _draw_walls(ax, boxes) -> None:
    from matplotlib.patches import Rectangle

    for k, (lo, hi) in enumerate(boxes):
        ax.add_patch(
            Rectangle(
                lo,
                hi[0] - lo[0],
                hi[1] - lo[1],
                color="0.35",
                alpha=0.6,
                linewidth=0,
                label="walls" if k == 0 else None,
            )
        )


def _limits(points: np.ndarray, regions) -> tuple[tuple[float, float], tuple[float, float]]:
    xs, ys = list(points[:, 0]), list(points[:, 1])
    for _, kind, a, b in regions:
        if kind == "halfspace":  # the boundary line near the points, so both sides show
            n = np.asarray(a, dtype=float)
            c = np.array([np.mean(points[:, 0]), np.mean(points[:, 1])])
            foot = c - (float(n @ c) - b) / float(n @ n) * n
            if n[1] == 0:  # a vertical boundary: only its x matters
                xs.append(foot[0])
            elif n[0] == 0:
                ys.append(foot[1])
            else:
                xs.append(foot[0])
                ys.append(foot[1])
        elif kind == "ball":
            xs += [a[0] - b, a[0] + b]
            ys += [a[1] - b, a[1] + b]
        else:
            xs += [v for v in (a[0], b[0]) if np.isfinite(v)]
            ys += [v for v in (a[1], b[1]) if np.isfinite(v)]
    pad = 0.05 * max(max(xs) - min(xs), max(ys) - min(ys), 1e-6)
    return (min(xs) - pad, max(xs) + pad), (min(ys) - pad, max(ys) + pad)


def _aspect(ax, lim) -> None:
    """Equal scales when the two coordinates are alike (positions), else each its own."""
    w, h = lim[0][1] - lim[0][0], lim[1][1] - lim[1][0]
    if 1 / 3 <= w / h <= 3:
        ax.set_aspect("equal", adjustable="box")


def _figure():
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 6), dpi=120)
    FigureCanvasAgg(fig)
    return fig


def plot_run(run: Any, res: Any, idx: Sequence[int], labels: list[str], title: str, out: Path):
    """Sample rollouts of an evaluated run on the env's two plot coordinates."""
    from dirl_cli.spec.ast import atoms

    env = run.bound.task.env
    ix, iy, names = axes(env)
    regions = _regions(env, names, atoms(run.bound.task.spec), ix, iy)
    pts = np.concatenate([res.trajectories[i, : int(res.lengths[i]) + 1][:, [ix, iy]] for i in idx])
    whole = res.extra.get("plot_points")  # an animation's frame: the axes of the whole rollouts
    shown = pts if whole is None else np.asarray(whole)[:, [ix, iy]]
    walls = wall_boxes(env, ix, iy)
    lim = _limits(
        np.concatenate([shown, *(np.array(w) for w in walls)]) if walls else shown, regions
    )
    fig = _figure()
    ax = fig.add_subplot()
    _draw_walls(ax, walls)
    _draw(ax, regions, lim)
    ok = res.extra.get("satisfied")
    for i in idx:
        L = int(res.lengths[i]) + 1
        p = res.trajectories[i, :L][:, [ix, iy]]
        st = res.stages[i, :L]
        for j in range(max(len(labels), 1)):
            seg = np.flatnonzero(np.minimum(st[:-1], max(len(labels) - 1, 0)) == j)
            if len(seg):
                cut = np.r_[seg, seg[-1] + 1]
                ax.plot(p[cut, 0], p[cut, 1], color=f"C{j % 10}", linewidth=0.8)
        ax.scatter(*p[-1], color="g" if ok is not None and ok[i] else "r", s=10, zorder=3)
    ax.scatter(*pts[0], color="k", s=10, label="start")
    for j, lab in enumerate(labels):
        ax.plot([], [], color=f"C{j % 10}", label=lab)
    return _finish(fig, ax, lim, (names[ix], names[iy]), title, out)


def _finish(fig: Any, ax: Any, lim: Any, xy: tuple[str, str], title: str, out: Path) -> Path:
    """Limits, axis names, aspect, legend and title; the figure saved to ``out``."""
    ax.set_xlim(*lim[0])
    ax.set_ylim(*lim[1])
    ax.set_xlabel(xy[0])
    ax.set_ylabel(xy[1])
    _aspect(ax, lim)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_title(title, fontsize=9)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, bbox_inches="tight")
    return out


def plot_world(envdef: GymnasiumEnvDef, atoms: Iterable[Any], out: Path, title: str) -> Path:
    """The regions of a task's atoms (or of nothing) and a few start states, on the plot
    coordinates (``dirl show --plot``)."""
    from dirl_cli.envs.gymnasium_env import GymnasiumSim

    ix, iy, names = axes(envdef)
    sim = GymnasiumSim(envdef)
    try:
        starts = sim.reset(sim.initial_states(50, np.random.default_rng(0)))
    finally:
        sim.close()
    pts = starts[:, [ix, iy]]
    regions = _regions(envdef, names, atoms, ix, iy)
    walls = wall_boxes(envdef, ix, iy)
    lim = _limits(np.concatenate([pts, *(np.array(w) for w in walls)]) if walls else pts, regions)
    fig = _figure()
    ax = fig.add_subplot()
    _draw_walls(ax, walls)
    _draw(ax, regions, lim)
    ax.scatter(pts[:, 0], pts[:, 1], color="k", s=6, label="50 start states")
    return _finish(fig, ax, lim, (names[ix], names[iy]), title, out)
