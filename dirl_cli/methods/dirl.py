"""DiRL (paper, Algorithm 1): the lazy Dijkstra search, learning each edge as it is needed.

The search (``planning.dijkstra``) asks ``edge_probability(edge, path)`` for an edge when
its source is popped; here that trains the edge's policy with the configured learner
(:mod:`dirl_cli.algos`) from the states the best path to the source reached, estimates
its success on fresh rollouts, and hands the policy, states and statistics to the
callback, which saves them (:class:`~dirl_cli.callbacks.RunSaver`) before the search
goes on. The final policy is the path policy of the chosen path (:class:`PathRollout`).

Determinism: every edge's random generator is derived from (seed, src, dst), and its start
states from the (deterministic) best path to its source, so an interrupted run resumed
with ``--resume`` yields the same policies as an uninterrupted one.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from dirl_cli import checkpoint as ck
from dirl_cli.algos import learner
from dirl_cli.bind import Bound
from dirl_cli.callbacks import EdgeFiles, TrainCallback
from dirl_cli.envs.edge import EdgeTask, roll_out
from dirl_cli.errors import CheckpointError, TrainingError
from dirl_cli.graph import Always, Edge
from dirl_cli.methods.base import TrainContext
from dirl_cli.planning.dijkstra import SearchEvents, search
from dirl_cli.planning.path_policy import PathPolicy
from dirl_cli.record import EdgeRecord, RunManifest
from dirl_cli.spec.printer import to_text
from dirl_cli.stats import wilson_interval

INITIAL_POOL = 5000  # start states drawn from the env's initial distribution


def edge_rng(seed: int, edge: Edge, purpose: int) -> np.random.Generator:
    """Independent, order-free random streams: (seed, src, dst, purpose)."""
    return np.random.default_rng([seed, edge.src, edge.dst, purpose])


def edge_task(bound: Bound, edge: Edge, start_states: np.ndarray) -> EdgeTask:
    """The learning problem of one edge: reach its target from ``start_states``, safely."""
    s, cfg = edge.safety, bound.task.train
    first, second = (s.pred, None) if isinstance(s, Always) else (s.first, s.second)
    return EdgeTask(
        sim=bound.sim,
        start_states=start_states,
        target=bound.pred_fn(bound.graph.target(edge)),
        safe_first=bound.pred_fn(first),
        safe_second=None if second is None else bound.pred_fn(second),
        horizon=cfg.steps_per_edge,
        needs_step=edge.src != bound.graph.initial,
        violation_penalty=cfg.violation_penalty,
        name=edge.key,
    )


def estimate(
    task: EdgeTask, policy, episodes: int, rng: np.random.Generator, batch: int | None = None
):
    """Success of ``policy`` on ``episodes`` fresh rollouts: (successes, steps, reached states)."""
    reached: list[np.ndarray] = []

    def keep(env) -> None:
        if env.success.any():
            reached.append(task.sim.get_states()[env.success])

    successes, _, steps = roll_out(task, policy, episodes, rng, batch=batch, on_batch=keep)
    states = np.concatenate(reached) if reached else np.zeros((0, task.sim.state_dim))
    return successes, steps, states


def load_edge_policy(run_dir: Path, rec: EdgeRecord):
    """The saved policy of one edge (the one place a run's policies are loaded)."""
    from dirl_cli.algos.nets import MLPPolicy

    tensors = ck.load_tensors(run_dir / rec.weights, rec.weights_sha256)
    try:
        return MLPPolicy.from_state(tensors, rec.architecture)
    except (KeyError, ValueError, TypeError) as e:
        raise CheckpointError(
            f"{run_dir / rec.weights}: weights do not fit the recorded architecture ({e})"
        ) from None


class PathRollout:
    """The path policy as a :class:`~dirl_cli.methods.base.RolloutPolicy`: each rollout
    keeps its stage (the path edge it is on) and the steps taken in it."""

    def __init__(self, policies: list[Any], targets: list[Any], act_dim: int):
        self.path = PathPolicy(policies, targets, act_dim)
        self.policies = self.path.policies

    def reset(self, obs: np.ndarray) -> None:
        self.stage, self.in_stage = self.path.start(len(obs))
        self.path.advance(obs, self.stage, self.in_stage)

    @property
    def finished(self) -> np.ndarray:
        return self.stage >= self.path.stages

    @property
    def progress(self) -> np.ndarray:
        return self.stage

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.path.act(obs, self.stage)

    def observe(self, obs: np.ndarray, stepped: np.ndarray) -> None:
        self.in_stage += stepped
        self.path.advance(obs, self.stage, self.in_stage)


class _Events(SearchEvents):
    def __init__(self, cb: TrainCallback):
        self.cb = cb

    def vertex_popped(self, u, cost, path, queue):
        self.cb.on_vertex(u, cost, list(queue))


class _EdgeTrainer:
    """``edge_probability`` for the search: cached edges are reused, others trained."""

    def __init__(self, ctx: TrainContext):
        self.b = ctx.bound
        self.run_dir = ctx.run_dir
        self.m = ctx.manifest
        self.cb = ctx.callback
        self.batch = ctx.estimate_batch
        self.reach: dict[str, np.ndarray] = {}
        self.policies: dict[str, Any] = {}  # edge key -> policy; replay mode re-runs the path's
        task = self.b.task
        rng = np.random.default_rng([task.seed, 1 << 20])
        self.initial_pool = self.b.sim.initial_states(INITIAL_POOL, rng)
        self.learn = learner(task.train.algo).learn_fn()

    def start_states(self, path: list[Edge]) -> np.ndarray:
        if not path:
            return self.initial_pool
        return self.reach[path[-1].key]

    def cached(self, edge: Edge, path_keys: list[str]) -> EdgeRecord | None:
        rec = self.m.edges.get(edge.key)
        if rec is None or not rec.done or rec.start_path != path_keys:
            return None
        try:
            states = ck.load_array(self.run_dir / rec.states, rec.states_sha256)
            ck.load_tensors(self.run_dir / rec.weights, rec.weights_sha256)
        except (CheckpointError, KeyError, TypeError, ValueError):
            return None  # damaged: retrain this edge
        self.reach[edge.key] = states
        return rec

    def replay_prefix(self, path: list[Edge]):
        """Where states cannot be restored: reach the end of ``path`` by re-running its policies."""
        from dirl_cli.planning.replay import ReplayPrefix

        for e in path:
            if e.key not in self.policies:  # trained before a --resume
                self.policies[e.key] = load_edge_policy(self.run_dir, self.m.edges[e.key])
        targets = [self.b.pred_fn(self.b.graph.target(e)) for e in path]
        return ReplayPrefix(
            self.b.sim,
            [self.policies[e.key] for e in path],
            targets,
            self.b.task.train.steps_per_edge,
        )

    def edge_probability(self, edge: Edge, path: list[Edge]) -> float:
        path_keys = [e.key for e in path]
        rec = self.cached(edge, path_keys)
        if rec is not None:
            self.cb.on_edge_start(edge, 0, True)
            self.cb.on_edge_end(edge, rec)
            return rec.estimate
        task, cfg = self.b.task, self.b.task.train
        start = self.start_states(path)
        etask = edge_task(self.b, edge, start)
        if path and not self.b.sim.can_restore:  # replay mode: drive the sim to the source
            etask.prefix = self.replay_prefix(path)
        self.cb.on_edge_start(edge, cfg.episodes_per_edge, False)
        t0 = time.perf_counter()

        def on_iter(info: dict[str, Any]):
            self.cb.on_iteration(edge, info)
            return None

        result = self.learn(
            etask, task.learner, edge_rng(task.seed, edge, 0), on_iter,
            episodes=cfg.episodes_per_edge,
        )  # fmt: skip
        succ, est_steps, states = estimate(
            etask, result.policy, cfg.estimate_episodes, edge_rng(task.seed, edge, 1), self.batch
        )
        wall = time.perf_counter() - t0
        tensors, arch = result.policy.to_state()
        key, n = edge.key, cfg.estimate_episodes
        lo, hi = wilson_interval(succ, n)
        rec = EdgeRecord(
            status="done",
            src=edge.src,
            dst=edge.dst,
            target=to_text(self.b.graph.target(edge)),
            safety=edge.safety.text(),
            estimate=succ / n,
            successes=succ,
            episodes=n,
            ci95=[lo, hi],
            cost=0.0 - math.log(succ / n) if succ else None,  # never -0.0
            train_env_steps=int(result.env_steps),
            estimate_env_steps=int(est_steps),
            env_steps=int(result.env_steps + est_steps),
            iterations=len(result.log),
            wall_s=round(wall, 3),
            start_path=path_keys,
            start_states=len(start),
            reached_states=len(states),
            architecture=arch,
            weights=f"edges/{key}.safetensors",
            weights_sha256="",  # filled by the saver
            states=f"states/{key}.npy",
            states_sha256="",
            log=f"logs/{key}.jsonl",
        )
        self.cb.on_edge_trained(edge, rec, EdgeFiles(tensors, states, result.log))
        self.reach[key] = states
        self.policies[key] = result.policy
        self.m.edges[key] = rec
        self.m.total_env_steps = self.m.sum_env_steps()
        self.cb.on_checkpoint(self.m)
        self.cb.on_edge_end(edge, rec)
        return rec.estimate


class DiRL:
    """The DiRL method (see the module docstring)."""

    name = "dirl"

    def train(self, ctx: TrainContext) -> RunManifest:
        b, m, cb = ctx.bound, ctx.manifest, ctx.callback
        trainer = _EdgeTrainer(ctx)
        m.start_mode = "restore" if b.sim.can_restore else "replay"
        cb.on_checkpoint(m)
        cb.on_start(ctx.run_dir, b.graph, m.done_edges())
        t0 = time.perf_counter()
        result = search(b.graph, trainer.edge_probability, _Events(cb))
        m.search_wall_s = round(time.perf_counter() - t0, 3)
        m.total_env_steps = m.sum_env_steps()
        m.processed = result.processed
        if not result.found:
            m.status = "failed"
            m.path = None
            cb.on_checkpoint(m)
            cb.on_finish(m)
            failed = ", ".join(
                f"{k} (p = {r.estimate:.3f}, {r.successes}/{r.episodes})"
                for k, r in m.edges.items()
            )
            raise TrainingError(
                f"no path to a final vertex: every route has an edge estimated at 0. Edges trained: {failed}. "
                f"The run is saved in {ctx.run_dir}; try more --episodes-per-edge or a longer train.steps_per_edge"
            )
        m.status = "complete"
        m.path = result.path
        m.path_edges = [e.key for e in result.edges]
        m.path_lower_bound = result.lower_bound
        cb.on_checkpoint(m)
        # the learning-curve hook: one row per completed run. DiRL's success here would be
        # the product of edge estimates, not a measured success, so none is claimed.
        cb.on_curve(
            {
                "env_steps": m.total_env_steps,
                "success": None,
                "episodes": 0,
                "ci95": None,
                "wall_s": m.search_wall_s,
                "path_lower_bound": m.path_lower_bound,
            }
        )
        cb.on_finish(m)
        return m

    def load_policy(self, run_dir: Path, manifest: RunManifest, bound: Bound) -> PathRollout:
        keys = manifest.path_edges or []
        policies = [load_edge_policy(run_dir, manifest.edges[k]) for k in keys]
        targets = [bound.pred_fn(bound.graph.region(v)) for v in (manifest.path or [])[1:]]
        return PathRollout(policies, targets, bound.sim.act_dim)
