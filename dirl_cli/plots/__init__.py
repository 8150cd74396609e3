"""Pictures (matplotlib, imported lazily; no pyplot): :mod:`~dirl_cli.plots.rooms` draws the
rooms map, :mod:`~dirl_cli.plots.trajectories` evaluated rollouts over it (or Fetch's in 3-D)."""

from __future__ import annotations

from dirl_cli.plots.rooms import (
    OBSTACLE_COLOR,
    REGION_COLOR,
    START_COLOR,
    WALL_COLOR,
    draw_rooms,
)
from dirl_cli.plots.trajectories import SAMPLES, check_plottable, plot_run, plot_trajectories

__all__ = [
    "OBSTACLE_COLOR",
    "REGION_COLOR",
    "SAMPLES",
    "START_COLOR",
    "WALL_COLOR",
    "check_plottable",
    "draw_rooms",
    "plot_run",
    "plot_trajectories",
]
