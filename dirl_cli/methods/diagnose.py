"""Why an edge failed, in words: for ``dirl train``'s message when no path is found.

For each edge estimated at 0 it says whether any training or estimate rollout reached the
target region, how close fresh rollouts of the learned policy came and where, and what the
world can tell about the edge (its :class:`~dirl_cli.envs.abilities.EdgeAdvice`: e.g. in a
rooms world whether the target is reachable through the open doors and how far), then
suggests what can actually help. Called once by :mod:`dirl_cli.methods.dirl` after a failed
search; it never raises (a diagnosis that cannot be made is left out).
"""

from __future__ import annotations

import json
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


def _start_states(bound: Any, run_dir: Path, rec: Any, rng) -> np.ndarray | None:
    """The states the edge was trained from: the start distribution, or where the best path
    to its source ended (stored in the run directory)."""
    from dirl_cli.run import checkpoint as ck
    from dirl_cli.run import layout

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
    task = hooks.edge_task(bound, edge, start, balance_atoms=False)  # its target is read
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
    from dirl_cli.core.errors import CheckpointError
    from dirl_cli.run import layout

    try:
        from dirl_cli.files import safeio

        log = layout.run_path(run_dir, rec.log)
        text = safeio.read_bytes(log, 64 << 20).decode("utf-8")
        rows = [json.loads(line) for line in text.splitlines() if line]
    except (OSError, ValueError, RecursionError, CheckpointError):
        return None
    rates = [
        r["success_rate"]
        for r in rows
        if isinstance(r, dict)
        and isinstance(r.get("success_rate"), int | float)
        and not isinstance(r.get("success_rate"), bool)
    ]
    return max(rates) if rates else None


def explain_edge(bound: Any, run_dir: Path, key: str, rec: Any, hooks: Hooks) -> list[str]:
    """Lines about one failed edge."""
    from dirl_cli.envs.abilities import EdgeAdvice, get

    graph = bound.graph
    edge = next(e for e in graph.edges if e.key == key)
    cfg = bound.task.train
    out = [f"edge u{edge.src} -> u{edge.dst} [{rec.target}] never succeeded:"]
    from dirl_cli.task.regions import empty_regions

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
    advice = get(bound, EdgeAdvice)
    if ro is not None:
        best, where, final = ro
        k = int(np.argmax(best))
        how = (
            advice.closest(float(best[k]), where[k], final)
            if advice is not None
            else f"reached a target value of {float(best[k]):.3g} at best (positive inside the region)"
        )
        out.append(f"  closest of {ROLLOUTS} fresh rollouts of the learned policy: {how}")
    if advice is not None:
        start = _start_states(bound, run_dir, rec, np.random.default_rng(0))
        if start is not None and len(start):
            out += advice.advice(bound, edge, start)
    else:
        out.append(
            f"  try: a larger train.episodes_per_edge (now {cfg.episodes_per_edge}), a longer "
            f"train.steps_per_edge (now {cfg.steps_per_edge}) if the target is far, or an "
            "intermediate subgoal (`reach A; reach B` instead of one long edge)"
        )
    return out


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
