"""Pictures of a world before training (``dirl show --plot``): matplotlib, Agg canvas, no pyplot.

Each env kind's :class:`~dirl_cli.envs.abilities.WorldPicture` draws it (rooms: the floor
plan with the spec's regions labelled by graph vertex, in its own package). Fetch: a top view of the table with the block's start region, the
random goal's region and the fixed goals. Any other gymnasium env: one frame of its own
``render()`` (``render_mode="rgb_array"``), or a one-line error when it has none.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from dirl_cli.core.errors import DirlError
from dirl_cli.envs.defs import FetchEnvDef, GymnasiumEnvDef

# gymnasium-robotics FetchPickAndPlace (v4) geometry, metres, world frame: the table body
# (pick_and_place.xml: table0 at (1.3, 0.75), half sizes 0.25 x 0.35), the gripper's start
# above which the block is placed within obj_range, and the goal's target_range.
TABLE_CENTRE = (1.3, 0.75)
TABLE_HALF = (0.25, 0.35)
GRIPPER_START = (1.3419, 0.7491)
OBJ_RANGE = 0.15
TARGET_RANGE = 0.15
DEFAULT_EPS = 0.05


def _figure(size=(6, 6)):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=120)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, out: Path) -> Path:
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, bbox_inches="tight")
    return out


def plot_fetch(envdef: FetchEnvDef, marks: Any, out: Path, title: str) -> Path:
    """The goals, the block's start region and the gripper's start, seen from above
    (``marks``: rooms only)."""
    from matplotlib.patches import Circle, Rectangle

    fig = _figure()
    ax = fig.add_subplot()
    (cx, cy), (hx, hy) = TABLE_CENTRE, TABLE_HALF
    ax.add_patch(Rectangle((cx - hx, cy - hy), 2 * hx, 2 * hy, facecolor="#d9c7a7", label="table"))
    gx, gy = GRIPPER_START
    ax.add_patch(
        Rectangle(
            (gx - OBJ_RANGE, gy - OBJ_RANGE),
            2 * OBJ_RANGE,
            2 * OBJ_RANGE,
            facecolor="#1f77b4",
            alpha=0.3,
            label="block start region",
        )
    )
    ax.add_patch(
        Rectangle(
            (gx - TARGET_RANGE, gy - TARGET_RANGE),
            2 * TARGET_RANGE,
            2 * TARGET_RANGE,
            facecolor="none",
            edgecolor="#2ca02c",
            linestyle="--",
            linewidth=1.5,
            label="random goal `goal` (x, y; z up to 0.45 above the table)",
        )
    )
    ax.plot(
        [gx], [gy], marker="+", color="k", markersize=10, linestyle="none", label="gripper start"
    )
    at: dict[tuple[float, float], list[str]] = {}  # goals above one another share a label
    for name, (x, y, z) in envdef.goals.items():
        eps = envdef.goal_eps.get(name, DEFAULT_EPS)
        ax.add_patch(Circle((x, y), eps, facecolor="#d62728", alpha=0.4))
        at.setdefault((x, y), []).append(f"{name} (z {z:.3f}, within {eps:g})")
    for (x, y), names in at.items():
        ax.annotate(
            "\n".join(names),
            (x, y),
            xytext=(0, -14),
            textcoords="offset points",
            fontsize=6,
            ha="center",
            va="top",
        )
    if envdef.goals:
        ax.plot(
            [],
            [],
            marker="o",
            color="#d62728",
            alpha=0.5,
            linestyle="none",
            label="fixed goal ObjAt(name)",
        )
    ax.set_xlim(cx - hx - 0.05, cx + hx + 0.05)
    ax.set_ylim(cy - hy - 0.05, cy + hy + 0.05)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_title(title + " (top view)", fontsize=9)
    return _save(fig, out)


def plot_gymnasium(envdef: GymnasiumEnvDef, marks: Any, out: Path, title: str) -> Path:
    """The env file's ``plot:`` coordinates with its declared atoms (``marks``), else the
    env's own ``render()`` after a reset."""
    import dataclasses

    import numpy as np

    if envdef.plot is not None:  # the env file names two coordinates to draw on
        from dirl_cli.plots.gym_world import plot_world as plot_gym_world

        return plot_gym_world(envdef, marks or (), out, title)
    from dirl_cli.envs.gymnasium_env import located_factory

    defn = dataclasses.replace(envdef, kwargs={**envdef.kwargs, "render_mode": "rgb_array"})
    make = located_factory(defn)
    frame, why = None, "its render() gives no rgb_array image"
    import warnings

    try:
        with warnings.catch_warnings():  # a renderer without a display warns, then raises
            warnings.simplefilter("ignore")
            env = make()
            try:
                env.reset(seed=0)
                frame = env.render()
            finally:
                env.close()
    except Exception as e:  # an env without an rgb_array render mode, or whose renderer fails
        why = f"rendering it with render_mode='rgb_array' failed: {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
    if not isinstance(frame, np.ndarray) or frame.ndim != 3:
        raise DirlError(
            f"environment `{envdef.name}` ({envdef.env_id}): {why}, so there is nothing to "
            "draw; name two observation coordinates with `plot: {x: DIM, y: DIM}` in its env "
            "file to draw on them, or use `dirl show` without --plot"
        )
    fig = _figure()
    ax = fig.add_subplot()
    ax.imshow(frame)
    ax.set_axis_off()
    ax.set_title(title, fontsize=9)
    return _save(fig, out)


class FetchPicture:
    """Fetch's :class:`~dirl_cli.envs.abilities.WorldPicture` (:func:`plot_fetch`)."""

    def __init__(self, envdef: FetchEnvDef):
        self.envdef = envdef

    def draw(self, out: Path, title: str, task: Any = None, graph: Any = None) -> Path:
        return plot_fetch(self.envdef, None, out, title)


class GymnasiumPicture:
    """A gymnasium world's :class:`~dirl_cli.envs.abilities.WorldPicture`
    (:func:`plot_gymnasium`, a task's atoms drawn where they are regions)."""

    def __init__(self, envdef: GymnasiumEnvDef):
        self.envdef = envdef

    def draw(self, out: Path, title: str, task: Any = None, graph: Any = None) -> Path:
        marks = None
        if task is not None:
            from dirl_cli.spec.ast import atoms

            marks = sorted(atoms(task.spec), key=str)
        return plot_gymnasium(self.envdef, marks, out, title)


def plot_world(envdef: Any, out: Path, title: str, task: Any = None, graph: Any = None) -> Path:
    """Draw ``envdef`` (with a task's regions, if any) to ``out``: the world's
    :class:`~dirl_cli.envs.abilities.WorldPicture`."""
    from dirl_cli.envs.abilities import WorldPicture, get

    picture = get(envdef, WorldPicture)
    if picture is None:
        raise DirlError(f"--plot cannot draw `{envdef.kind}` environments")
    return picture.draw(out, title, task, graph)
