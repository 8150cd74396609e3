"""Pictures (matplotlib, imported lazily; no pyplot): :mod:`~dirl_cli.plots.trajectories`
draws evaluated rollouts through each env kind's ``plot_run`` (the rooms map and its rollouts
are in :mod:`dirl_cli.envs.rooms.plots`), :mod:`~dirl_cli.plots.gym_world` a gymnasium world
on two coordinates."""

from __future__ import annotations

from dirl_cli.plots.trajectories import SAMPLES, check_plottable, plot_run

__all__ = ["SAMPLES", "check_plottable", "plot_run"]
