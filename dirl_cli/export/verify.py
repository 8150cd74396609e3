"""An export's own verification: dirl's path policy rolled out, and each exported piece
compared with it (programs against the numpy predicates, modules against the policy)."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from dirl_cli.core.errors import DirlError
from dirl_cli.export.path import ExportedPath
from dirl_cli.predicates.program import compile_numpy


def sample_rollouts(run: Any, episodes: int, seed: int = 0):
    """Rollouts of dirl's own path policy: (obs (n, H+1, d), stages (n, H+1), actions, lengths)."""
    from dirl_cli.lifecycle.evaluate import default_horizon, rollout
    from dirl_cli.planning.path_policy import PathPolicy

    horizon = default_horizon(run)
    traj, stages, lengths = rollout(run, episodes, horizon, np.random.default_rng([seed, 7]))
    targets = [run.bound.pred_fn(run.graph.region(v)) for v in run.path[1:]]
    pp = PathPolicy(run.policies, targets, run.bound.sim.act_dim)
    actions = np.stack([pp.act(traj[:, t], stages[:, t]) for t in range(traj.shape[1])], axis=1)
    return traj, stages, actions, lengths


def check_programs(ep: ExportedPath, obs: np.ndarray) -> float:
    """Largest gap between each program and its numpy predicate on ``obs``; raises if wrong."""
    worst = 0.0
    for st, node in zip(ep.stages, ep.programs, strict=True):
        if node is None:
            continue
        edge = ep.run.graph.edge(st["src"], st["dst"])
        want = np.asarray(ep.run.bound.pred_fn(ep.run.graph.target(edge))(obs), dtype=np.float64)
        got = compile_numpy(node)(obs)
        with np.errstate(invalid="ignore"):
            same_inf = np.isinf(want) & (want == got)
            gap = np.where(same_inf, 0.0, np.abs(want - got))
        tol = 1e-9 * (1.0 + np.abs(np.where(np.isfinite(want), want, 0.0)))
        bad = ~(gap <= tol)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise DirlError(
                f"internal: the compiled target `{st['target']}` disagrees with its predicate "
                f"(value {got[i]:g} instead of {want[i]:g} at observation {obs[i].tolist()})"
            )
        worst = max(worst, float(gap.max(initial=0.0)))
    return worst


def run_module(module: Any, obs: np.ndarray, dtype: torch.dtype = torch.float32):
    """Drive ``module`` along recorded trajectories (n, T, d): (actions, stages), each per step."""
    n, T, _ = obs.shape
    stage = torch.zeros(n, dtype=torch.long)
    steps = torch.zeros(n, dtype=torch.long)
    acts, stages = [], []
    with torch.no_grad():
        for t in range(T):
            a, stage, steps = module(torch.as_tensor(obs[:, t], dtype=dtype), stage, steps)
            acts.append(a.double().numpy())
            stages.append(stage.numpy())
    return np.stack(acts, axis=1), np.stack(stages, axis=1)


def compare(module: Any, traj, stages, actions, lengths, dtype: torch.dtype) -> dict[str, Any]:
    """How well ``module`` reproduces dirl's path policy on its own rollouts."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny batches: a thread pool only contends
    try:
        got_a, got_s = run_module(module, traj, dtype)
    finally:
        torch.set_num_threads(threads)
    T = traj.shape[1]
    live = np.arange(T)[None, :] <= lengths[:, None]  # steps each rollout really took
    stage_ok = (got_s == stages) | ~live
    err = np.abs(got_a - actions)[live]
    return {
        "episodes": len(traj),
        "steps": int(live.sum()),
        "stage_mismatches": int((~stage_ok).sum()),
        "max_action_error": float(err.max(initial=0.0)),
    }
