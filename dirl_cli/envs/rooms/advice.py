"""A rooms edge that failed, in the world's words (its
:class:`~dirl_cli.envs.abilities.EdgeAdvice`, which :mod:`dirl_cli.methods.diagnose` asks for): the
room fresh rollouts got stuck in, whether the target is reachable through the open doors of
the env file, how many steps the route needs, and a room to split the edge at.
"""

from __future__ import annotations

from collections import Counter, deque
from typing import Any

import numpy as np


def _open_doors(world: Any) -> dict[tuple[int, int], list[tuple[int, int]]]:
    adj: dict[tuple[int, int], list[tuple[int, int]]] = {r: [] for r in world.rooms()}
    for a, b, is_open in world.doors():
        if is_open:
            adj[a].append(b)
            adj[b].append(a)
    return adj


def _search(world: Any, sources) -> dict[tuple[int, int], tuple[int, tuple[int, int] | None]]:
    """Room -> (doors crossed, previous room) on a shortest route of open doors from ``sources``."""
    adj = _open_doors(world)
    best: dict[tuple[int, int], tuple[int, tuple[int, int] | None]] = {
        r: (0, None) for r in sorted(sources) if r in adj
    }
    todo = deque(best)
    while todo:
        u = todo.popleft()
        for v in adj[u]:
            if v not in best:
                best[v] = (best[u][0] + 1, u)
                todo.append(v)
    return best


def door_distances(world: Any, sources: set[tuple[int, int]]) -> dict[tuple[int, int], int]:
    """Doors crossed on the shortest route from any room in ``sources`` to every reachable room."""
    return {r: d for r, (d, _) in _search(world, sources).items()}


def _target_rooms(graph: Any, edge: Any) -> list[tuple[int, int]]:
    from dirl_cli.spec.ast import atoms

    return [
        (int(a.args[0]), int(a.args[1]))
        for a in atoms(graph.target(edge))
        if a.name == "reach" and len(a.args) == 2
    ]


class RoomsAdvice:
    """The rooms world's :class:`~dirl_cli.envs.abilities.EdgeAdvice`."""

    def __init__(self, world: Any):
        self.world = world

    def closest(self, best: float, where: np.ndarray, finals: np.ndarray) -> str:
        world = self.world
        at = place(world, np.asarray(where)[:2])
        ends = Counter(place(world, p) for p in np.asarray(finals)[:, :2])
        end, n_end = ends.most_common(1)[0]
        return (
            f"came within {-best:.2f} (L1) of the target box, in {at}; "
            f"{n_end}/{len(finals)} rollouts ended in {end}"
        )

    def advice(self, bound: Any, edge: Any, starts: np.ndarray) -> list[str]:
        return _reachability(self.world, bound, edge, starts, bound.task.train)


def place(world: Any, point: np.ndarray) -> str:
    """Where a free point lies, in words: ``room (r, c)`` or ``the doorway (a)-(b)``."""
    p = np.asarray(point, dtype=np.float64).reshape(1, 2)
    r, c = (int(x) for x in world.room_of(p)[0])
    if r >= 0:
        return f"room ({r}, {c})"
    for a, b, is_open in world.doors():
        lo, hi = world.door_box(a, b)
        if is_open and bool(np.all((p[0] >= lo) & (p[0] <= hi))):
            return f"the doorway {a}-{b}"
    return "a wall"


def _reachability(world, bound, edge, start: np.ndarray, cfg) -> list[str]:
    targets = _target_rooms(bound.graph, edge)
    if not targets:
        return []
    srcs = {tuple(int(x) for x in rc) for rc in world.room_of(start[:, :2]) if rc[0] >= 0}
    dist = door_distances(world, srcs)
    src_txt = ", ".join(str(s) for s in sorted(srcs))
    env_file = bound.task.env_path.name
    unreachable = [t for t in targets if t not in dist]
    if unreachable:
        t = unreachable[0]
        return [
            f"  unreachable: no route of open doors leads from room {src_txt} to room {t} "
            f"(blocked_doors in {env_file}); no training setting can help: change the spec "
            "(`dirl show` draws the doors) or open a door in the env file"
        ]
    t = min(targets, key=lambda x: dist[x])
    d = dist[t]
    need = max(0.0, d * world.period - (world.room_size / 4) * 2)  # centre box to centre box
    from dirl_cli.envs.edge import ROUTE_FIT, horizon_for
    from dirl_cli.envs.rooms.reach import RoomsRoutes

    target, safe = _edge_ground(bound, edge)
    steps = RoomsRoutes(world).route_steps(target, safe, start)
    finite = steps[np.isfinite(steps)] if steps is not None else np.zeros(0)
    route = float(finite.max()) if len(finite) else None
    horizon = cfg.steps_per_edge
    if route is not None:
        need = route
        if cfg.route_horizon:
            horizon = horizon_for(route, cfg.steps_per_edge)
    lines = [
        f"  reachable: room {t} is {d} door(s) from room {src_txt}; its route takes ~{need:.0f} "
        f"steps at full speed (the edge's step limit: {horizon})"
    ]
    if route is not None and route > ROUTE_FIT * horizon:
        n = horizon_for(route, 0)  # the horizon the route sets, as `dirl train` would
        lines.append(f"  try: train.steps_per_edge: {n} or more, or subgoals in between (below)")
    if d >= 2:
        way = RoomsRoutes(world).waypoints(target, safe, start, cfg.steps_per_edge)
        if way:
            lines.append(
                f"  try: split the edge into legs of at most {cfg.steps_per_edge} steps, each "
                f"checked on the route: `{_split_text(bound, edge, way)}`"
            )
    if cfg.algo == "ars" and bound.task.learner.step_size < 1.0:
        lines.append("  try: train.ars.step_size: 1.0 (measured best on rooms, docs/benchmarks.md)")
    lines.append(
        f"  a larger train.episodes_per_edge (now {cfg.episodes_per_edge}) helps only if training "
        "rollouts ever reached the target"
    )
    return lines


def _edge_ground(bound: Any, edge: Any):
    """(target, safe ground) of ``edge``: its target's value, and the states its safety
    allows at some point (either part of ``b1 then b2``)."""
    from dirl_cli.graph import Always

    s = edge.safety
    parts = [s.pred] if isinstance(s, Always) else [s.first, s.second]
    fns = [bound.pred_fn(p) for p in parts]

    def safe(x):
        return np.max([np.asarray(f(x), dtype=np.float64) for f in fns], axis=0)

    return bound.pred_fn(bound.graph.target(edge)), safe


def _split_text(bound: Any, edge: Any, way: list[str]) -> str:
    """The edge as a sequence through the subgoals ``way``, under the edge's safety."""
    from dirl_cli.graph import Always
    from dirl_cli.spec.printer import to_text

    seq = "; ".join([*way, to_text(bound.graph.target(edge))])
    s = edge.safety
    if isinstance(s, Always) and to_text(s.pred) != "true":
        return f"({seq}) ensuring {to_text(s.pred)}"
    return seq
