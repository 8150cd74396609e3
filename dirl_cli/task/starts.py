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
START_CHUNK = 16_384
"""Draws tested at a time until START_SAMPLES are kept."""


def _edge_starts(bound: Any, edge: Any, sampling: Any, rng) -> Any:
    """States an edge may start from: the start distribution's for an edge out of the
    initial vertex, else states of its source region (inside the world's free space)."""
    import numpy as np

    from dirl_cli.envs.abilities import RegionPoints, StateValidity, get

    graph = bound.graph
    if edge.src == graph.initial:
        return bound.sim.initial_states(START_SAMPLES, rng)
    if sampling is None:  # a world whose states cannot be drawn may know points of the region
        points = get(bound, RegionPoints)
        if points is None:
            return None
        return points.region_starts(bound.pred_fn(graph.region(edge.src)), START_SAMPLES)
    pts = sampling.uniform_states(REGION_DRAWS, rng)
    region = bound.pred_fn(graph.region(edge.src))
    valid = get(bound.sim, StateValidity)
    found, count = [], 0
    # the first START_SAMPLES draws that are kept, looked for a chunk at a time (the tests
    # are per state, so the same ones as over all the draws at once)
    for lo in range(0, len(pts), START_CHUNK):
        part = pts[lo : lo + START_CHUNK]
        keep = np.asarray(region(part), dtype=np.float64) > 0
        if valid is not None:
            keep &= np.asarray(valid.states_valid(part), dtype=bool)
        found.append(part[keep])
        count += int(np.count_nonzero(keep))
        if count >= START_SAMPLES:
            break
    return np.concatenate(found)[:START_SAMPLES] if count else None
