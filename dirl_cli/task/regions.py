"""Subgoal regions that no state satisfies, found before training.

A vertex region of the abstract graph (an edge's target) is a Boolean combination of the
world's atoms; a world that can decide whether one is empty says so through its
:class:`~dirl_cli.envs.abilities.RegionEmptiness` (rooms: exactly, since every atom is about
an axis-aligned box). Worlds without it are not checked (nothing is said), nor regions it
cannot decide.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from dirl_cli.task.starts import _edge_starts, edge_ground  # edge_ground: imported from here too


@dataclass(frozen=True)
class EmptyRegion:
    vertex: int
    text: str  # the region's predicate
    why: str = ""  # the world's reason (its EmptinessReason), "" where it gives none


@dataclass(frozen=True)
class ImpossibleEdge:
    src: int
    dst: int
    text: str  # the edge's target, and its safety when it has one
    why: str  # in the world's words (the doors, the safe set, the steps)


@dataclass(frozen=True)
class RegionReport:
    empty: list[EmptyRegion]
    blocks_every_path: bool  # no route from the initial vertex to a final one avoids them
    impossible: list[ImpossibleEdge] = field(default_factory=list)

    @property
    def found(self) -> bool:
        """Some subgoal is empty or some edge cannot succeed."""
        return bool(self.empty or self.impossible)

    def lines(self, edges: bool = True) -> list[str]:
        """The report, one line per problem; ``edges=False`` leaves out the edges that cannot
        succeed (`dirl train` warns only of empty subgoals while some route can succeed: the
        search leaves such an edge untrained, and `dirl check` names it)."""
        out = [
            f"subgoal u{r.vertex}: no state satisfies `{r.text}`: {r.why}, so every edge into it fails"
            if r.why
            else f"subgoal u{r.vertex}: no state satisfies `{r.text}` (its predicates' boxes do "
            "not overlap), so every edge into it fails"
            for r in self.empty
        ]
        if edges:
            out += [
                f"edge u{e.src} -> u{e.dst} `{e.text}` cannot succeed: {e.why}"
                for e in self.impossible
            ]
        if self.found and self.blocks_every_path:
            see = (
                "`dirl probe` shows what each coordinate and atom reach"
                if any(r.why for r in self.empty)
                else "`dirl show` draws the world and its boxes"
            )
            out.append("every route of the spec's graph passes an empty subgoal or an edge that cannot "
                       f"succeed: the task cannot succeed; change the spec or the env file ({see})")  # fmt: skip
        return out


def impossible_edges(bound: Any, empty: set[int]) -> list[ImpossibleEdge]:
    """The edges of ``bound``'s graph the world shows cannot succeed before any training
    (its :class:`~dirl_cli.envs.abilities.RouteLength`): no route from the states the edge starts from reaches its
    target through its safe set, or, where the task sets its step limit
    (``train.route_horizon`` off), none within ``train.steps_per_edge`` steps. Edges into an
    empty subgoal (``empty``) are left to that report."""
    import numpy as np

    from dirl_cli.envs.abilities import Reachability, RegionSampling, RouteLength, get
    from dirl_cli.envs.edge import horizon_for
    from dirl_cli.graph import Always
    from dirl_cli.spec.printer import to_text

    routes = get(bound, RouteLength)
    if routes is None:
        return []
    reach = get(bound, Reachability)
    sampling = get(bound, RegionSampling)
    cfg = bound.task.train
    rng = np.random.default_rng(0)
    out = []
    for edge in bound.graph.edges:
        if edge.dst in empty or edge.src in empty:
            continue
        starts = _edge_starts(bound, edge, sampling, rng)
        if starts is None or not len(starts):
            continue
        target, safe = edge_ground(bound, edge)
        text = to_text(bound.graph.target(edge))
        parts = (
            [edge.safety.pred]
            if isinstance(edge.safety, Always)
            else [edge.safety.first, edge.safety.second]
        )
        if any(to_text(p) != "true" for p in parts):
            text += f" ensuring {edge.safety.text()}"
        need = routes.route_steps(target, safe, starts)
        if need is None:
            continue
        need = np.asarray(need, dtype=np.float64)
        if not np.isfinite(need).any():
            why = routes.why_unreachable(target, safe, starts) or "no route reaches its target"
            out.append(ImpossibleEdge(edge.src, edge.dst, text, why))
            continue
        if cfg.route_horizon or reach is None:
            continue
        if not np.asarray(reach.reachable(target, safe, starts, cfg.steps_per_edge)).any():
            n = horizon_for(float(need[np.isfinite(need)].max()), 0)
            out.append(ImpossibleEdge(edge.src, edge.dst, text,
                f"its route takes at least {float(need[np.isfinite(need)].min()):.0f} steps at full "
                f"speed, beyond train.steps_per_edge = {cfg.steps_per_edge}; {n} steps would reach "
                f"it (train.steps_per_edge: {n}){_split(routes, target, safe, starts, cfg.steps_per_edge, text)}"))  # fmt: skip
    return out


def _split(routes: Any, target, safe, starts, steps: int, text: str) -> str:
    """``, or split it: `...``` with subgoals whose legs each fit ``steps`` (checked by the
    world's routes), or "" when none is found."""
    way = routes.waypoints(target, safe, starts, steps)
    if not way:
        return ""
    head, _, guard = text.partition(" ensuring ")
    spec = "; ".join([*way, head])
    return (
        f", or split the edge into `({spec}) ensuring {guard}`"
        if guard
        else f", or split the edge into `{spec}`"
    )


def empty_regions(task: Any) -> RegionReport | None:
    """What the world shows about ``task``'s graph before training: the vertex regions no
    state satisfies (its :class:`~dirl_cli.envs.abilities.RegionEmptiness`) and the edges that cannot succeed
    (:func:`impossible_edges`), or None where the world can decide neither."""
    from dirl_cli.envs.abilities import EmptinessReason, RegionEmptiness, RouteLength, get

    emptiness = get(task, RegionEmptiness)
    reason = get(task, EmptinessReason)
    if emptiness is None and get(task, RouteLength) is None:
        return None
    from dirl_cli.spec.printer import to_text
    from dirl_cli.task.bind import bind_task

    bound = bind_task(task)  # binds the atoms; builds no simulator unless an edge is checked
    try:
        graph = bound.graph
        empty = []
        for v in graph.vertices:
            if v.id == graph.initial or emptiness is None:
                continue
            value = bound.pred_fn(v.region)
            if emptiness.region_empty(v.region, value):
                text = to_text(v.region)
                why = (reason.why_empty(v.region, value) if reason is not None else None) or ""
                if why.startswith(f"`{text}` "):  # the region is that one atom
                    why = "it " + why[len(text) + 3 :]
                empty.append(EmptyRegion(v.id, text, why))
        bad = {r.vertex for r in empty}
        impossible = impossible_edges(bound, bad)
        cut = {(e.src, e.dst) for e in impossible}
        seen, todo = {graph.initial}, [graph.initial]
        while todo:
            u = todo.pop()
            for e in graph.outgoing(u):
                if e.dst not in bad and (e.src, e.dst) not in cut and e.dst not in seen:
                    seen.add(e.dst)
                    todo.append(e.dst)
        blocked = not any(f in seen for f in graph.finals)
        return RegionReport(empty, blocked, impossible)
    finally:
        bound.close()
