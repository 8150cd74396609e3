"""The rooms map: walls, obstacle, start and subgoal boxes (matplotlib, imported lazily).

Drawn like the paper's figures: the column coordinate ``s1`` runs to the right and the
row coordinate ``s0`` runs up, so room (0, 0) is at the bottom left. Walls are grey,
obstacle boxes red, the start box blue. No pyplot: figures are built on the Agg canvas
directly, so nothing global (backend, current figure) is touched.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from dirl_cli.envdefs import RoomsEnvDef

WALL_COLOR = "#7f7f7f"
OBSTACLE_COLOR = "#d62728"
START_COLOR = "#1f77b4"
REGION_COLOR = "#2ca02c"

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
    from dirl_cli.envs.rooms import RoomsWorld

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
