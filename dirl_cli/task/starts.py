"""What an edge is checked from before training: its target and safe ground, bound, and
the states it may start from (shared by :mod:`dirl_cli.task.regions`, what cannot succeed,
and :mod:`dirl_cli.task.legs`, what is split into legs)."""

from __future__ import annotations

from typing import Any


def edge_ground(bound: Any, edge: Any):
    """(target, safe ground) of ``edge``, bound: its target's value, and the value of the
    states its safety allows at some point (either part of ``b1 then b2``)."""
    import numpy as np

    from dirl_cli.graph import Always

    s = edge.safety
    parts = [s.pred] if isinstance(s, Always) else [s.first, s.second]
    fns = [bound.pred_fn(p) for p in parts]
    target = bound.pred_fn(bound.graph.target(edge))
    if len(fns) == 1:
        return target, fns[0]

    def safe(x):  # b1 then b2: a point of either part is safe ground
        return np.maximum(fns[0](x), fns[1](x))

    return target, safe


START_SAMPLES = 64
"""Start states drawn for each edge whose reach is checked before training."""
REGION_DRAWS = 200_000
"""Uniform draws over the world from which a subgoal's states are kept (rejection)."""


def _edge_starts(bound: Any, edge: Any, sampling: Any, rng) -> Any:
    """States an edge may start from: the start distribution's for an edge out of the
    initial vertex, else states of its source region (inside the world's free space)."""
    import numpy as np

    from dirl_cli.envs.abilities import StateValidity, get

    graph = bound.graph
    if edge.src == graph.initial:
        return bound.sim.initial_states(START_SAMPLES, rng)
    if sampling is None:
        return None
    pts = sampling.uniform_states(REGION_DRAWS, rng)
    keep = np.asarray(bound.pred_fn(graph.region(edge.src))(pts), dtype=np.float64) > 0
    valid = get(bound.sim, StateValidity)
    if valid is not None:
        keep &= np.asarray(valid.states_valid(pts), dtype=bool)
    return pts[keep][:START_SAMPLES] if keep.any() else None
