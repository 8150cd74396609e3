"""A rooms edge that failed, in the world's words (its
:class:`~dirl_cli.envs.abilities.EdgeAdvice`, which :mod:`dirl_cli.diagnose` asks for): the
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
        r, c = (int(x) for x in world.room_of(np.asarray(where)[None, :2])[0])
        ends = Counter(tuple(int(x) for x in rc) for rc in world.room_of(finals[:, :2]))
        (er, ec), n_end = ends.most_common(1)[0]
        return (
            f"came within {-best:.2f} (L1) of the target box, in room ({r}, {c}); "
            f"{n_end}/{len(finals)} rollouts ended in room ({er}, {ec})"
        )

    def advice(self, bound: Any, edge: Any, starts: np.ndarray) -> list[str]:
        return _reachability(self.world, bound, edge, starts, bound.task.train)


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
    lines = [
        f"  reachable: room {t} is {d} door(s) from room {src_txt}; the move is at most 1 per "
        f"axis a step, so it takes at least ~{need:.0f} steps (train.steps_per_edge = {cfg.steps_per_edge})"
    ]
    if cfg.steps_per_edge < need * 1.1:
        lines.append(
            f"  try: train.steps_per_edge: {int(np.ceil(need * 1.3))} or more, or a subgoal in "
            "between (below)"
        )
    if d >= 2:
        split = _checked_split(world, bound, edge, srcs, t)
        if split is not None:
            mid, route = split
            lines.append(
                f"  try: split the edge with a room on the way, e.g. `reach({mid[0]}, {mid[1]}); "
                f"reach({t[0]}, {t[1]})` (route: {' -> '.join(str(r) for r in route)})"
            )
    if cfg.algo == "ars" and bound.task.learner.step_size < 1.0:
        lines.append("  try: train.ars.step_size: 1.0 (measured best on rooms, docs/benchmarks.md)")
    lines.append(
        f"  a larger train.episodes_per_edge (now {cfg.episodes_per_edge}) helps only if training "
        "rollouts ever reached the target"
    )
    return lines


def _shortest_routes(world: Any, srcs: set, dst, limit: int = 64) -> list[list[tuple[int, int]]]:
    """Shortest routes of open doors from a room of ``srcs`` to ``dst`` (at most ``limit``)."""
    dist = door_distances(world, {dst})
    adj = _open_doors(world)
    starts = [s for s in sorted(srcs) if s in dist]
    if not starts:
        return []
    best = min(dist[s] for s in starts)
    out: list[list[tuple[int, int]]] = []

    def walk(route):
        if len(out) >= limit:
            return
        u = route[-1]
        if u == dst:
            out.append(list(route))
            return
        for v in sorted(adj[u]):
            if dist.get(v) == dist[u] - 1:
                walk([*route, v])

    for s in starts:
        if dist[s] == best:
            walk([s])
    return out


def _checked_split(world: Any, bound: Any, edge: Any, srcs: set, t) -> tuple[Any, list] | None:
    """A room on a shortest open-door route to ``t`` whose centre box the edge's safe set
    allows, with the suggested split checked: it parses, its subgoal region (inside the
    safe set) is not empty, and both halves are reachable through open doors. None when no
    room passes."""
    from dirl_cli.graph import Always
    from dirl_cli.spec import parse_spec

    s = edge.safety
    parts = [s.pred] if isinstance(s, Always) else [s.first, s.second]
    fns = [bound.pred_fn(p) for p in parts]
    for route in _shortest_routes(world, srcs, t):
        inner = route[1:-1]
        middle = (len(inner) - 1) / 2  # nearest the middle first, then nearest the target
        for k in sorted(range(len(inner)), key=lambda k: (abs(k - middle), -k)):
            mid = inner[k]
            lo, hi = world.centre_box(mid)
            g = np.linspace(0.05, 0.95, 7)
            pts = lo + (hi - lo) * np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
            safe = np.max([np.asarray(f(pts), dtype=np.float64) for f in fns], axis=0) > 0
            if not safe.any():
                continue  # the subgoal would lie where the spec forbids
            text = f"reach({mid[0]}, {mid[1]}); reach({t[0]}, {t[1]})"
            try:
                parse_spec(text)
            except Exception:
                continue
            if mid not in door_distances(world, srcs) or t not in door_distances(world, {mid}):
                continue
            return mid, route
    return None
