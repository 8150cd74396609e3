"""Roll a final policy out from the start distribution and judge it by the spec's monitor.

The one place "how often does this policy satisfy the specification" is computed:
``dirl eval`` (:mod:`dirl_cli.lifecycle.evaluate`), export verification, and the methods' learning
curves (fresh rollouts judged by the monitor, whatever the method) all use it. A policy is
a :class:`~dirl_cli.methods.base.RolloutPolicy` (batched, stateful: ``reset``, ``act``,
``observe``, ``finished``, ``progress``); success is "some prefix satisfies the spec".
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dirl_cli.core.stats import wilson_interval
from dirl_cli.spec.ast import atoms
from dirl_cli.spec.semantics import satisfied_by_prefix
from dirl_cli.task.bind import Bound


def default_horizon(bound: Bound, edge_steps: dict[str, int] | None = None) -> int:
    """The task's eval horizon: ``eval.horizon``, else the steps of the longest path, each
    edge at its own step limit (``edge_steps``: edge key -> steps, as recorded) or
    ``train.steps_per_edge`` (then steps_per_edge x the longest path)."""
    h = bound.task.eval.horizon
    if h is not None:
        return h
    g, steps = bound.graph, bound.task.train.steps_per_edge
    edge_steps = edge_steps or {}
    depth = {g.initial: 0}
    for u in g.topological():  # a graph with legs numbers its waypoints last
        for e in g.outgoing(u):
            n = max(steps, edge_steps.get(e.key, 0))
            depth[e.dst] = max(depth.get(e.dst, 0), depth.get(u, 0) + n)
    return max(depth[f] for f in g.finals)


def rollout(
    bound: Bound,
    pol: Any,
    n: int,
    horizon: int,
    rng: np.random.Generator,
    batch: int | None = None,
):
    """Roll a RolloutPolicy out from the start distribution, whatever its method.

    Returns (obs (n, H+1, d), progress (n, H+1), lengths (n,)); a rollout the policy has
    finished is frozen from then on and its length is the step it finished at."""
    sim = bound.sim
    from dirl_cli.envs.abilities import PreferredBatch, get

    preferred = get(sim, PreferredBatch)
    batch = (
        batch or (preferred.preferred_batch if preferred is not None else None) or n
    )  # a pool's size: no swapping
    all_obs, all_stage, all_len = [], [], []
    for lo in range(0, n, batch):
        m = min(batch, n - lo)
        obs = sim.reset(sim.initial_states(m, rng))
        traj = np.zeros((m, horizon + 1, sim.obs_dim))
        stages = np.zeros((m, horizon + 1), dtype=np.int64)
        lengths = np.full(m, horizon, dtype=np.int64)
        pol.reset(obs)
        lengths[pol.finished] = 0
        traj[:, 0], stages[:, 0] = obs, pol.progress
        for t in range(1, horizon + 1):
            active = ~pol.finished
            if not active.any():  # every rollout is finished: freeze the rest
                traj[:, t:] = traj[:, t - 1 : t]
                stages[:, t:] = stages[:, t - 1 : t]
                break
            obs = sim.step(pol.act(obs), active)
            pol.observe(obs, active)
            lengths[active & pol.finished] = t
            traj[:, t], stages[:, t] = obs, pol.progress
        all_obs.append(traj)
        all_stage.append(stages)
        all_len.append(lengths)
    return np.concatenate(all_obs), np.concatenate(all_stage), np.concatenate(all_len)


def judge(bound: Bound, traj: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Boolean monitor of the spec on each trajectory (up to its own length)."""
    spec = bound.task.spec
    n, T1, d = traj.shape
    flat = traj.reshape(-1, d)
    vals = {a: (bound.fns[a](flat) > 0).reshape(n, T1) for a in atoms(spec)}
    ok = np.zeros(n, dtype=bool)
    # The verdict is a function of the atoms' values and the length alone, and rollouts of
    # one policy repeat them (1000 rollouts of 16-rooms phi5: 5 distinct), so each distinct
    # one is judged once (docs/benchmarks.md, "Rooms: CPU per env step").
    table = np.stack(list(vals.values()), axis=-1) if vals else np.zeros((n, T1, 0), bool)
    seen: dict[tuple[int, bytes], bool] = {}
    for i in range(n):
        L = int(lengths[i]) + 1
        key = (L, table[i, :L].tobytes())
        if key not in seen:
            seen[key] = satisfied_by_prefix(spec, {a: v[i, :L] for a, v in vals.items()}, length=L)
        ok[i] = seen[key]
    return ok


def eval_rng(seed: int) -> np.random.Generator:
    """The random stream of ``dirl eval --seed SEED``'s rollouts."""
    return np.random.default_rng([seed, 7])


def judged(
    bound: Bound, policy: Any, episodes: int, rng: np.random.Generator, horizon: int | None = None
) -> tuple[np.ndarray, np.ndarray, int]:
    """(satisfied (episodes,), stage reached at the end (episodes,), horizon) of ``policy``
    on ``episodes`` fresh rollouts (the task's eval horizon by default), each judged by the
    spec's monitor."""
    horizon = horizon or default_horizon(bound)
    traj, stages, lengths = rollout(bound, policy, episodes, horizon, rng)
    return judge(bound, traj, lengths), stages[:, -1], horizon


def judged_success(
    bound: Bound, policy: Any, episodes: int, rng: np.random.Generator
) -> tuple[int, int]:
    """(successes, horizon) of ``policy`` on ``episodes`` fresh rollouts of the task's eval
    horizon, each judged by the spec's monitor."""
    ok, _, horizon = judged(bound, policy, episodes, rng)
    return int(ok.sum()), horizon


def curve_row(env_steps: int, wins: int, n: int, wall_s: float, **extra: Any) -> dict[str, Any]:
    """One learning-curve row (``callbacks.on_curve``): success of ``wins`` in ``n`` fresh
    rollouts with its 95% Wilson interval, then the method's own ``extra`` fields."""
    return {
        "env_steps": env_steps,
        "success": wins / n,
        "episodes": n,
        "ci95": list(wilson_interval(wins, n)),
        "wall_s": wall_s,
        **extra,
    }
