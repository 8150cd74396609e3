"""Why an edge failed, in words: for ``dirl train``'s message when no path is found.

For each edge estimated at 0 it says whether any training or estimate rollout reached the
target region, how close fresh rollouts of the learned policy came and where (for rooms:
the room they got stuck in), and whether the target looks unreachable from the edge's start
states (for rooms: a search over the open doors of the env file), then suggests what can
actually help. Called once by :mod:`dirl_cli.methods.dirl` after a failed search; it never raises
(a diagnosis that cannot be made is left out).
"""

from __future__ import annotations

import json
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

ROLLOUTS = 200  # fresh rollouts of a failed edge's policy


@dataclass(frozen=True)
class Hooks:
    """What the diagnosis needs from the method: the edge's learning problem and a saved
    edge policy (passed in, so that this module never imports the method)."""

    edge_task: Callable[..., Any]  # (bound, edge, start_states) -> EdgeTask
    load_policy: Callable[..., Any]  # (run_dir, EdgeRecord) -> policy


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


def _start_states(bound: Any, run_dir: Path, rec: Any, rng) -> np.ndarray | None:
    """The states the edge was trained from: the start distribution, or where the best path
    to its source ended (stored in the run directory)."""
    from dirl_cli import checkpoint as ck
    from dirl_cli import layout

    path = rec.start_path or []
    if not path:
        return bound.sim.initial_states(ROLLOUTS, rng)
    prev = ck.read_manifest(run_dir).edges.get(path[-1])
    if prev is None:
        return None
    return ck.load_array(layout.run_path(run_dir, prev.states), prev.states_sha256)


def _rollouts(bound: Any, edge: Any, rec: Any, run_dir: Path, hooks: Hooks):
    """(best target value per rollout, state where it peaked, final state) of fresh rollouts."""
    from dirl_cli.envs.edge import EdgeVecEnv

    rng = np.random.default_rng([0, edge.src, edge.dst, 99])
    start = _start_states(bound, run_dir, rec, rng)
    if start is None or len(start) == 0 or (rec.start_path and not bound.sim.can_restore):
        return None
    policy = hooks.load_policy(run_dir, rec)
    task = hooks.edge_task(bound, edge, start)
    env = EdgeVecEnv(task, ROLLOUTS)
    obs = env.reset(rng)
    best = np.asarray(task.target(obs), dtype=np.float64).copy()
    where = obs.copy()
    while not env.done.all():
        live = ~env.done
        obs, _, _, _ = env.step(policy.act(obs))
        val = np.asarray(task.target(obs), dtype=np.float64)
        better = live & (val > best)
        best[better] = val[better]
        where[better] = obs[better]
    return best, where, obs


def _training_best(run_dir: Path, rec: Any) -> float | None:
    from dirl_cli import layout
    from dirl_cli.errors import CheckpointError

    try:
        log = layout.run_path(run_dir, rec.log)
        from dirl_cli import safeio

        text = safeio.read_bytes(log, 64 << 20).decode("utf-8")
        rows = [json.loads(line) for line in text.splitlines() if line]
    except (OSError, ValueError, RecursionError, CheckpointError):
        return None
    rates = [
        r["success_rate"]
        for r in rows
        if isinstance(r, dict) and isinstance(r.get("success_rate"), int | float)
        and not isinstance(r.get("success_rate"), bool)
    ]
    return max(rates) if rates else None


def explain_edge(bound: Any, run_dir: Path, key: str, rec: Any, hooks: Hooks) -> list[str]:
    """Lines about one failed edge."""
    from dirl_cli.envdefs import RoomsEnvDef

    graph = bound.graph
    edge = next(e for e in graph.edges if e.key == key)
    cfg = bound.task.train
    out = [f"edge u{edge.src} -> u{edge.dst} [{rec.target}] never succeeded:"]
    from dirl_cli.regions import empty_regions

    report = empty_regions(bound.task)
    if report is not None and any(r.vertex == edge.dst for r in report.empty):
        out.append(f"  its target is empty: no state satisfies `{rec.target}`; change the spec")
        return out
    best_rate = _training_best(run_dir, rec)
    if best_rate is not None:
        ever = "some" if best_rate > 0 else "no"
        out.append(
            f"  training: {ever} rollout reached the target (best iteration: {best_rate:.3f} of its "
            f"rollouts); the estimate: {rec.successes}/{rec.episodes}"
        )
    ro = None
    try:
        ro = _rollouts(bound, edge, rec, run_dir, hooks)
    except Exception:  # a diagnosis is best effort; the failure itself is already reported
        ro = None
    rooms = isinstance(bound.task.env, RoomsEnvDef)
    world = None
    if rooms:
        from dirl_cli.envs.rooms import RoomsWorld

        world = RoomsWorld(bound.task.env)
    if ro is not None:
        best, where, final = ro
        k = int(np.argmax(best))
        gap = -float(best[k])
        place = ""
        if world is not None:
            r, c = (int(x) for x in world.room_of(where[k, :2])[0])
            ends = Counter(tuple(int(x) for x in rc) for rc in world.room_of(final[:, :2]))
            (er, ec), n_end = ends.most_common(1)[0]
            place = f", in room ({r}, {c}); {n_end}/{len(final)} rollouts ended in room ({er}, {ec})"
        how = (
            f"came within {gap:.2f} (L1) of the target box"
            if world is not None
            else f"reached a target value of {-gap:.3g} at best (positive inside the region)"
        )
        out.append(f"  closest of {ROLLOUTS} fresh rollouts of the learned policy: {how}{place}")
    if world is not None:
        out += _rooms_reachability(world, bound, run_dir, edge, rec, cfg)
    else:
        out.append(
            f"  try: a larger train.episodes_per_edge (now {cfg.episodes_per_edge}), a longer "
            f"train.steps_per_edge (now {cfg.steps_per_edge}) if the target is far, or an "
            "intermediate subgoal (`reach A; reach B` instead of one long edge)"
        )
    return out


def _rooms_reachability(world, bound, run_dir: Path, edge, rec, cfg) -> list[str]:
    targets = _target_rooms(bound.graph, edge)
    if not targets:
        return []
    rng = np.random.default_rng(0)
    start = _start_states(bound, run_dir, rec, rng)
    if start is None or len(start) == 0:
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


def explain_failure(bound: Any, manifest: Any, run_dir: Path, hooks: Hooks) -> str:
    """The diagnosis of every edge estimated at 0, as text (empty when none can be made)."""
    lines: list[str] = []
    for key, rec in manifest.edges.items():
        if rec.status == "done" and rec.successes == 0:
            try:
                lines += explain_edge(bound, run_dir, key, rec, hooks)
            except Exception:  # never hide the failure behind a broken diagnosis
                continue
    return "\n".join(lines)
