"""``dirl eval``: run a run's final policy from the start distribution and judge every whole
trajectory with the Boolean monitor of the specification itself (not with the graph).

Method-agnostic: :func:`load_run` binds the saved task (:mod:`dirl_cli.task.bind`) and asks the
run's method (``manifest.method``) for its :class:`~dirl_cli.methods.base.RolloutPolicy`;
:func:`rollout` only resets, steps and observes it. For DiRL that policy is the path
policy, and ``progress`` is the number of path edges completed (the per-edge table).

Success is "some prefix satisfies the spec" (the paper's semantics of an infinite rollout,
cut at the horizon), reported with the sample count and a 95% Wilson interval.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dirl_cli.core.errors import CheckpointError, DirlError, UsageError
from dirl_cli.core.registry import method as get_method
from dirl_cli.core.stats import wilson_interval
from dirl_cli.graph.abstract import AbstractGraph
from dirl_cli.methods.base import Method, RolloutPolicy
from dirl_cli.run.record import RunManifest
from dirl_cli.run.run import Run
from dirl_cli.task import rollouts
from dirl_cli.task.bind import Bound, bind_task


class IncompleteRunError(CheckpointError):
    """A run without a final policy (running, interrupted, crashed or failed)."""

    def __init__(self, message: str, state: str):
        super().__init__(message)
        self.state = state


# the trajectories of one evaluation batch are held in memory: refuse what cannot fit
MAX_TRAJECTORY_BYTES = 4 << 30


@dataclass
class LoadedRun:
    """A run directory, its checked record, its task bound again and its final policy."""

    run_dir: Path
    record: RunManifest
    bound: Bound
    policy: RolloutPolicy
    method: Method | None = None
    """The run's method (None: a policy evaluated on its own, without path policies)."""

    @property
    def graph(self) -> AbstractGraph:
        return self.bound.graph

    @property
    def path(self) -> list[int]:
        return self.record.path or []

    @property
    def path_edges(self) -> list[str]:
        return self.record.path_edges or []

    @property
    def policies(self) -> list[Any]:
        """The edge policies of the path (methods with a path policy; empty otherwise)."""
        return [] if self.method is None else self.method.path_policies(self.policy)

    def close(self) -> None:
        self.bound.close()


def load_run(
    run_dir: str | Path,
    *,
    require_complete: bool = True,
    trust_code: bool = False,
    **sim_kwargs: Any,
) -> LoadedRun:
    """Read, check and bind a run; load its method's final policy (when complete).

    ``trust_code`` allows a ``kind: gymnasium`` env saved in the run (it imports and calls
    Python code); every other check is :meth:`~dirl_cli.run.run.Run.task`'s."""
    run = Run.open(run_dir)
    task = run.task(trust_code=trust_code)
    if require_complete and not run.complete:
        raise IncompleteRunError(
            f"{run.dir}: there is no policy to evaluate: {run.state_hint()}", run.state()
        )
    bound = bind_task(task, recorded=run.record.graph, **sim_kwargs)  # its own legs
    try:
        run.check_path(bound.graph)
        method = get_method(run.record.method)
        policy = run.verify(bound, method)
    except BaseException:
        bound.close()
        raise
    return LoadedRun(run.dir, run.record, bound, policy, method)


@dataclass
class EvalResult:
    episodes: int
    successes: int
    horizon: int
    seed: int
    stage_reached: np.ndarray  # (episodes,) how many path edges each rollout completed
    trajectories: np.ndarray | None = None  # (episodes, horizon + 1, obs_dim), kept for plots
    stages: np.ndarray | None = None  # (episodes, horizon + 1) stage at each step
    lengths: np.ndarray | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def rate(self) -> float:
        return self.successes / self.episodes

    @property
    def ci95(self) -> tuple[float, float]:
        return wilson_interval(self.successes, self.episodes)


def default_horizon(run: LoadedRun) -> int:
    """The eval horizon of the run's task (:func:`dirl_cli.task.rollouts.default_horizon`)."""
    steps = {k: r.steps_per_edge for k, r in run.record.edges.items() if r.steps_per_edge}
    return rollouts.default_horizon(run.bound, steps)


def rollout(
    run: LoadedRun, n: int, horizon: int, rng: np.random.Generator, batch: int | None = None
):
    """Roll the run's policy out from the start distribution (:func:`dirl_cli.task.rollouts.rollout`)."""
    return rollouts.rollout(run.bound, run.policy, n, horizon, rng, batch)


def judge(run: LoadedRun, traj: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Boolean monitor of the spec on each trajectory (:func:`dirl_cli.task.rollouts.judge`)."""
    return rollouts.judge(run.bound, traj, lengths)


def evaluate(
    run: LoadedRun,
    episodes: int,
    seed: int,
    horizon: int | None = None,
    batch: int | None = None,
    keep: bool = False,
) -> EvalResult:
    if episodes < 1:
        raise UsageError("--episodes must be at least 1")
    horizon = horizon or default_horizon(run)
    size = min(batch or episodes, episodes) * (horizon + 1) * (run.bound.sim.obs_dim + 1) * 8
    if size > MAX_TRAJECTORY_BYTES:
        raise DirlError(
            f"{episodes:,} rollouts of horizon {horizon:,} need {size / 2**30:,.1f} GiB of "
            f"trajectories (at most {MAX_TRAJECTORY_BYTES >> 30} GiB); lower --episodes "
            "or --horizon"
        )
    rng = rollouts.eval_rng(seed)
    traj, stages, lengths = rollout(run, episodes, horizon, rng, batch)
    ok = judge(run, traj, lengths)
    res = EvalResult(
        episodes=episodes,
        successes=int(ok.sum()),
        horizon=horizon,
        seed=seed,
        stage_reached=stages[:, -1],
        trajectories=traj if keep else None,
        stages=stages if keep else None,
        lengths=lengths if keep else None,
    )
    res.extra["satisfied"] = ok
    return res


def summary(run: LoadedRun, res: EvalResult) -> dict[str, Any]:
    lo, hi = res.ci95
    per_edge = []
    reached = res.stage_reached
    for j, key in enumerate(run.path_edges):
        started = int((reached >= j).sum())
        done = int((reached >= j + 1).sum())
        elo, ehi = wilson_interval(done, started) if started else (0.0, 1.0)
        rec = run.record.edges[key]
        per_edge.append(
            {
                "edge": key,
                "target": rec.target,
                "started": started,
                "completed": done,
                "rate": done / started if started else None,
                "ci95": [elo, ehi],
                "train_estimate": rec.estimate,
            }
        )
    m = run.record
    return {
        "run": str(run.run_dir),
        "spec": m.spec,
        "success_rate": res.rate,
        "ci95": [lo, hi],
        "successes": res.successes,
        "episodes": res.episodes,
        "horizon": res.horizon,
        "seed": res.seed,
        "path": run.path,
        "path_completed": int((reached >= len(run.path_edges)).sum()),
        "per_edge": per_edge,
        "train_env_steps": int(m.total_env_steps),
        "path_lower_bound": m.path_lower_bound,
    }
