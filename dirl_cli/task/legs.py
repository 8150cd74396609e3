"""DiRL's edges refined into legs where the world knows a route longer than one edge learns.

With ``train.route_horizon`` on (a task that does not set ``steps_per_edge``) and a world
that declares :class:`~dirl_cli.envs.abilities.RouteLength`, an edge whose route
from the states it starts from takes more than ``ROUTE_FIT x train.steps_per_edge`` steps
at full speed is split into legs through the world's waypoints
(:meth:`RouteLength.waypoints`, each leg within that many steps): each leg is an edge of
its own in DiRL's graph (:func:`dirl_cli.graph.legs.split_edges`: its own policy, key,
record and estimate; the edge's safety on every leg), so the search, the saved path,
``--resume``, ``dirl eval``, the edge store and every export backend see ordinary edges.
A trajectory satisfying the legs satisfies the edge, and the run's success is judged by
the spec's own monitor, never by the graph. An edge whose waypoints the world cannot give
keeps one edge at its route's horizon (:func:`~dirl_cli.envs.edge.horizon_for`).

Deterministic: the start states are those :mod:`dirl_cli.task.regions` checks (the start
distribution's, or states of the source region, from a fixed stream), so the graph of a
run is the same wherever its task is bound (training, a resume, eval, export); the graph
the run recorded is checked against it (``DiRL.verify``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

LEG_METHODS = ("dirl",)
"""Methods that train the graph's edges one by one, and so learn legs as edges."""


def wants_legs(task: Any) -> bool:
    """Whether ``task``'s edges may be split: DiRL, with each edge's horizon from its route."""
    return task.train.method in LEG_METHODS and bool(task.train.route_horizon)


def refine(bound: Any) -> tuple[Any, dict]:
    """(graph, atoms): ``bound.graph`` with every edge too long for one edge split into legs
    (unchanged where none is, or :func:`wants_legs` is false), and the bound functions of
    the waypoints' atoms that the spec does not have."""
    from dirl_cli.core.errors import DirlError
    from dirl_cli.envs.abilities import RegionSampling, RouteLength, get
    from dirl_cli.envs.edge import ROUTE_FIT
    from dirl_cli.envs.registry import predicate_registry
    from dirl_cli.graph import Always
    from dirl_cli.predicates.bind import check_spec
    from dirl_cli.spec.parser import parse_predicate
    from dirl_cli.task.starts import _edge_starts, edge_ground

    graph, task = bound.graph, bound.task
    if not wants_legs(task):
        return graph, {}
    routes = get(bound, RouteLength)
    if routes is None:
        return graph, {}
    sampling = get(bound, RegionSampling)
    steps = task.train.steps_per_edge
    limit = ROUTE_FIT * steps
    registry = predicate_registry(task.env)
    rng = np.random.default_rng(0)
    plans = []
    for edge in graph.edges:
        starts = _edge_starts(bound, edge, sampling, rng)
        if starts is None or not len(starts):
            continue
        target, safe = edge_ground(bound, edge)
        need = routes.route_steps(target, safe, starts)
        if not isinstance(edge.safety, Always):  # b1 then b2: the legs before the last keep b1
            safe = bound.pred_fn(edge.safety.first)
        if need is None:
            continue
        need = np.asarray(need, dtype=np.float64)
        finite = need[np.isfinite(need)]
        if not len(finite) or finite.max() <= limit:
            continue
        way = routes.waypoints(target, safe, starts[np.isfinite(need)], steps)
        if not way:
            continue
        try:
            preds = [parse_predicate(w) for w in way]
        except DirlError:
            continue  # not a predicate: the world broke its contract, the edge stays one
        if any(check_spec(p, registry, task.env) for p in preds):
            continue  # a waypoint the world's own predicates refuse: the edge stays one
        plans.append((edge, preds))
    return _split(bound, plans, registry)


def recorded_legs(bound: Any, recorded: dict) -> tuple[Any, dict]:
    """The bound graph split into the legs a run's saved graph records (each waypoint
    vertex's ``leg_of`` and region, in id order), and the waypoints' atoms; the graph as it
    is when the record has none. A record whose legs do not parse, bind or name an edge of
    the task's graph is a damaged run (CheckpointError); whether the result is the saved
    graph exactly is the method's check (``DiRL.verify``)."""
    from dirl_cli.core.errors import CheckpointError, DirlError
    from dirl_cli.envs.registry import predicate_registry
    from dirl_cli.predicates.bind import check_spec
    from dirl_cli.spec.parser import parse_predicate

    task, graph = bound.task, bound.graph
    verts = recorded.get("vertices") if isinstance(recorded, dict) else None
    chains: dict[str, list[str]] = {}
    for v in verts if isinstance(verts, list) else []:
        if isinstance(v, dict) and v.get("leg_of"):
            chains.setdefault(str(v["leg_of"]), []).append(v.get("region"))
    if not chains:
        return graph, {}
    registry = predicate_registry(task.env)
    plans = []
    for key, regions in chains.items():
        try:
            src, dst = (int(x) for x in key.split("-"))
            edge = graph.edge(src, dst)
            preds = [parse_predicate(str(r)) for r in regions]
        except (ValueError, KeyError, DirlError) as e:
            raise CheckpointError(
                f"manifest.json: the saved graph's legs of edge {key} are not legs of this "
                f"task's graph ({e}); the run is damaged"
            ) from None
        problems = [p for pred in preds for p in check_spec(pred, registry, task.env)]
        if problems:
            raise CheckpointError(
                f"manifest.json: a waypoint of edge {key} does not bind ({problems[0]}); the "
                "run is damaged"
            )
        plans.append((edge, preds))
    return _split(bound, plans, registry)


def _split(bound: Any, plans: list, registry: Any) -> tuple[Any, dict]:
    """``bound.graph`` with each planned edge split through its (checked) waypoints, and the
    bound functions of the waypoints' atoms."""
    from dirl_cli.graph.legs import split_edges
    from dirl_cli.predicates.bind import bind_atoms

    fns: dict = {}
    for _, preds in plans:
        for p in preds:
            fns.update(bind_atoms(p, registry, bound.task.env))
    return split_edges(bound.graph, plans), fns
