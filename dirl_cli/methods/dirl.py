"""DiRL (paper, Algorithm 1): the lazy Dijkstra search, learning each edge as it is needed.

The search (``planning.dijkstra``) asks ``edge_probability(edge, path)`` for an edge when
its source is popped; here that trains the edge's policy with the configured learner
(:mod:`dirl_cli.algos`) from the states the best path to the source reached, estimates
its success on fresh rollouts, and hands the policy, states and statistics to the
callback, which saves them (:class:`~dirl_cli.run.callbacks.RunSaver`) before the search
goes on. The final policy is the path policy of the chosen path (:class:`PathRollout`).

Determinism: every edge's random generator is derived from its key (``edges.edge_key``:
its world, target, safety, the keys of the edges whose reached states it starts from, the
learner and its settings, the seed), and its start states from the (deterministic) best
path to its source, so an interrupted run resumed with ``--resume`` yields the same
policies as an uninterrupted one, and an edge read from the edge store
(:mod:`dirl_cli.store`, ``ctx.store``) is the edge this run would have trained: a run
whose edges come from the store is bit-identical to the run that trained them. The run's
own saved edges come first (a resume), then the store, then training.

Sibling edges in parallel (``dirl train --workers N``): when a vertex is popped the search
asks for every edge out of it to a vertex not yet popped, all from the same start states,
before it pops anything else. The search announces that list (``prefetch``); the first
uncached edge is trained here and the others in N - 1 worker processes
(:mod:`dirl_cli.methods.parallel`) at the same time. Results are taken in the search's own
order, so records, checkpoints and progress events come in the order of ``--workers 1``,
and since these are exactly the edges the sequential search trains (no speculative
training), paths, estimates, weight files and env-step totals do not depend on N.
"""

from __future__ import annotations

import math
import time
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dirl_cli.core.errors import TrainingError
from dirl_cli.core.stats import wilson_interval
from dirl_cli.envs.abilities import has_discrete_actions
from dirl_cli.graph import Edge
from dirl_cli.methods.base import MethodBase, TrainContext
from dirl_cli.methods.edges import (
    TrainedEdge,
    after_retry,
    better_try,
    edge_horizon,
    edge_key,
    edge_task,
    from_store,
    load_edge_policy,
    load_edge_states,
    own_budget,
    retry_budget,
    retry_key,
    shared_retries,
    train_edge,
    train_once,
    weak_path_edge,
    weak_retry_episodes,
    weak_retry_learner,
)
from dirl_cli.methods.parallel import EdgePool
from dirl_cli.planning.dijkstra import SearchEvents, search
from dirl_cli.planning.path_policy import PathPolicy
from dirl_cli.run import layout
from dirl_cli.run.callbacks import EdgeFiles, TrainCallback
from dirl_cli.run.record import EdgeRecord, RunManifest
from dirl_cli.spec.printer import to_text
from dirl_cli.store import EdgeKey, digest, world_identity

if TYPE_CHECKING:  # annotations only: a method module never imports the binding layer
    from dirl_cli.task.bind import Bound

INITIAL_POOL = 5000  # start states drawn from the env's initial distribution
SUPERSEDED = "superseded"
"""The status of an edge record trained from start states that a retry of an edge before it
changed (:meth:`_EdgeTrainer.supersede`): never reused, trained again when the search asks."""


def count_env_steps(m: RunManifest) -> None:
    """``total_env_steps`` and ``trained_env_steps``: the edges' and those of the records that
    a retry superseded and that were trained again (``method_data["superseded"]``)."""
    m.count_env_steps()
    gone = m.method_data.get("superseded", [])
    m.total_env_steps += sum(g["env_steps"] for g in gone)
    m.trained_env_steps = (m.trained_env_steps or 0) + sum(
        g["env_steps"] - g["reused_env_steps"] for g in gone
    )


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


def read_log(run_dir: Path, rec: EdgeRecord) -> list[dict[str, Any]]:
    """An edge's saved per-iteration log rows."""
    import json

    from dirl_cli.core.errors import CheckpointError
    from dirl_cli.files import safeio

    path = run_dir / rec.log
    try:
        text = safeio.read_bytes(path, 64 << 20).decode("utf-8")
        rows = [json.loads(line) for line in text.splitlines() if line]
    except (OSError, ValueError, RecursionError) as e:
        raise CheckpointError(
            f"{path}: not an edge log (one JSON object a line: {type(e).__name__}); the run "
            "is damaged: restore the file, or train the task again in a new run"
        ) from None
    if not all(isinstance(r, dict) for r in rows):
        raise CheckpointError(f"{path}: not an edge log (one JSON object a line)")
    return rows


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
        self.store = ctx.store
        mode = "restore" if self.b.sim.can_restore else "replay"
        self.world = digest(world_identity(task.env, mode))
        self.stream_world = digest(world_identity(task.env, mode, streams=True))
        self.keys: dict[str, EdgeKey] = {}  # edge key -> the key of its policy and states
        self.pool = EdgePool(ctx.run_dir, ctx.workers - 1, self.store) if ctx.workers > 1 else None
        self.pending: dict[str, Any] = {}  # edge key -> Future of a sibling trained in a worker
        self.retry: dict[str, int] = {}  # edge key -> training episodes its retry may spend
        self.weak: set[str] = set()  # of those, the path edges retried for their estimate
        self.horizons: dict[tuple, int] = {}  # (edge key, path keys) -> the edge's step limit

    def retry_given_up(self) -> bool:
        """Before a failed search fails the run: mark every edge whose learner gave up before
        any success, with budget left, for a fresh-seed retry; False when there is none, or
        when the last search did not ask for an edge marked before (it does not need it)."""
        if self.retry:
            return False
        self.retry = {
            k: n for k, r in self.m.edges.items() if r.done and (n := retry_budget(self.b, r))
        }
        return bool(self.retry)

    def retry_weak(self, path: list[Edge]) -> bool:
        """After a search found ``path``: when its estimated success is below
        ``train.path_target``, mark the first of its edges that may be retried for it
        (:func:`weak_path_edge`) for a retry on a budget of its own (:func:`weak_retry_learner`
        says with which learner); False
        when there is none, or when the last search did not ask for an edge marked before."""
        if self.retry:
            return False
        got = weak_path_edge(self.b, self.m.edges, [e.key for e in path])
        if got is None:
            return False
        self.retry[got[0]] = got[1]
        self.weak.add(got[0])
        return True

    def supersede(self, key: str) -> None:
        """The kept policy of edge ``key`` changed: every done record trained from states its
        old policy reached is superseded (not reused; trained again when asked for), and so is
        every step limit worked out from those states (a resumed run works them out afresh)."""
        for rec in self.m.edges.values():
            if rec.done and key in rec.start_path:
                rec.status = SUPERSEDED
        self.horizons = {at: h for at, h in self.horizons.items() if key not in at[1]}

    def start_states(self, path: list[Edge]) -> np.ndarray:
        if not path:
            return self.initial_pool
        return self.reach[path[-1].key]

    def key(self, edge: Edge, path: list[Edge]) -> EdgeKey:
        """The edge's key from the start states ``path`` reached (its first attempt's)."""
        start = [self.keys[e.key] for e in path]
        horizon = self.steps(edge, path) if self.b.task.train.route_horizon else None
        return edge_key(self.b, edge, start, self.world, self.batch, self.stream_world, horizon)

    def steps(self, edge: Edge, path: list[Edge]) -> int:
        """The edge's step limit from the start states ``path`` reached (:func:`edge_horizon`)."""
        at = (edge.key, tuple(e.key for e in path))
        if at not in self.horizons:
            self.horizons[at] = edge_horizon(self.b, edge, self.start_states(path))
        return self.horizons[at]

    def record_key(self, edge: Edge, path: list[Edge], rec: EdgeRecord) -> EdgeKey:
        """The key of a saved edge's policy and states: its recorded ``store_key`` (a retry's
        key is its last attempt's); a record without one (a run written before the store)
        makes the edge and every edge after it unstorable."""
        k = self.key(edge, path)
        if not rec.store_key:
            return EdgeKey(k.inputs, k.key, k.stream, storable=False)
        if rec.store_key == k.key:
            return k
        from dirl_cli.methods.edges import episodes_per_iteration

        per_iter = episodes_per_iteration(self.b.task.learner)
        full = self.b.task.train.episodes_per_edge
        common = shared_retries(self.b.task)
        for n in range(1, len(rec.retries) + 1):  # the budget left, or one of its own
            spent = sum(r["iterations"] for r in rec.retries[:n])
            left = full - spent * per_iter
            shared = not own_budget(n, common) and left >= 2 * per_iter
            r = retry_key(k, n, left if shared else full, common)
            if r.key == rec.store_key:
                return r
            # of a weak path edge: its value learner on its own budget, or (a run written
            # before the value learners retried it) ARS on a whole one
            for other, episodes in ((weak_retry_learner(self.b), weak_retry_episodes(self.b)),
                                    (None, full)):  # fmt: skip
                r = retry_key(k, n, episodes, 0, other)
                if r.key == rec.store_key:
                    return r
        return EdgeKey(k.inputs, rec.store_key, k.stream, storable=False)

    def cached(self, edge: Edge, path: list[Edge]) -> EdgeRecord | None:
        rec = self.m.edges.get(edge.key)
        if rec is None or not rec.done or rec.start_path != [e.key for e in path]:
            return None
        # a damaged saved edge is an error, never silently retrained
        states = load_edge_states(self.run_dir, rec, self.b.sim)
        self.policies[edge.key] = load_edge_policy(
            self.run_dir, rec, self.b.sim, algo=self.b.task.train.algo
        )
        self.reach[edge.key] = states
        self.keys[edge.key] = self.record_key(edge, path, rec)
        return rec

    def replay_prefix(self, path: list[Edge]):
        """Where states cannot be restored: reach the end of ``path`` by re-running its policies."""
        from dirl_cli.planning.replay import ReplayPrefix

        for e in path:
            if e.key not in self.policies:  # trained before a --resume
                self.policies[e.key] = load_edge_policy(
                    self.run_dir, self.m.edges[e.key], self.b.sim, algo=self.b.task.train.algo
                )
        targets = [self.b.pred_fn(self.b.graph.target(e)) for e in path]
        return ReplayPrefix(
            self.b.sim,
            [self.policies[e.key] for e in path],
            targets,
            [self.m.edges[e.key].step_limit(self.b.task.train.steps_per_edge) for e in path],
        )

    def prefix(self, path: list[Edge]):
        return self.replay_prefix(path) if path and not self.b.sim.can_restore else None

    def prefetch(self, edges: list[Edge], path: list[Edge]) -> None:
        """Called by the search before it asks for ``edges`` (the siblings out of one popped
        vertex, all started from ``path``): with ``workers > 1``, every edge but the first
        that is not cached starts training in a worker process now. The search then asks for
        them in its own order and :meth:`edge_probability` waits for each result."""
        if self.pool is None:
            return
        keys = [e.key for e in path]
        todo = [e for e in edges if not self.is_cached(e, keys) and not self.in_store(e, path)]
        if len(todo) < 2:
            return
        start = self.start_states(path)
        for e in todo[1:]:
            k = self.key(e, path)
            self.pending[e.key] = self.pool.submit(e, path, start, self.batch, k)

    def in_store(self, edge: Edge, path: list[Edge]) -> bool:
        """Whether the store holds a record of the edge (checked in full when it is asked for)."""
        if self.store is None:
            return False
        k = self.key(edge, path)
        return k.storable and self.store.has(k.key)

    def is_cached(self, edge: Edge, path_keys: list[str]) -> bool:
        rec = self.m.edges.get(edge.key)
        return rec is not None and rec.done and rec.start_path == path_keys

    def edge_probability(self, edge: Edge, path: list[Edge]) -> float:
        path_keys = [e.key for e in path]
        episodes = self.retry.pop(edge.key, None)
        rec = self.cached(edge, path) if episodes is None else None
        if rec is not None:
            self.cb.on_edge_start(edge, 0, True)
            self.cb.on_edge_end(edge, rec)
            return rec.estimate
        cfg = self.b.task.train
        start = self.start_states(path)
        key = self.key(edge, path)
        old = self.m.edges[edge.key] if episodes is not None else None
        weak = old is not None and edge.key in self.weak
        self.weak.discard(edge.key)
        # a weak path edge's retry has a budget and a noise of its own whatever the task
        shared = 0 if weak else shared_retries(self.b.task)
        other = weak_retry_learner(self.b) if weak else None
        if old is not None:  # a retry: a record of its own, on the streams of the first attempt
            key = retry_key(key, len(old.retries) + 1, episodes, shared, other)
        fut = self.pending.pop(edge.key, None)
        out = from_store(self.store, key, self.b, edge) if fut is None else None
        self.cb.on_edge_start(edge, episodes or cfg.episodes_per_edge, out is not None)

        def on_iter(info: dict[str, Any]):
            self.cb.on_iteration(edge, info)
            return None

        if out is None and fut is not None and not fut.cancel():
            out = fut.result()  # trained in a worker (no per-iteration progress from there)
        elif out is None:  # trained here (a retry: a budget and a stream of its own)
            attempt = 0 if old is None else len(old.retries) + 1
            out = train_once(self.store, key, self.b, edge, lambda: train_edge(
                self.b, edge, start, self.prefix(path), self.batch, on_iter,
                attempt=attempt, episodes=episodes, key=key, shared=shared, other=other))  # fmt: skip
        if weak:  # the better try is kept; a new policy supersedes the edges after it
            out, won = better_try(old, read_log(self.run_dir, old), out,
                                  self.policies[edge.key], self.reach[edge.key])  # fmt: skip
            if won:
                self.supersede(edge.key)
            else:
                key = self.keys[edge.key]
        elif old is not None:  # a retry's log goes after the earlier runs'
            out = after_retry(old, read_log(self.run_dir, old), out)
        tensors, arch = out.policy.to_state()
        rec = self.record(edge, path_keys, len(start), out, arch)
        rec.store_key = key.key
        rec.steps_per_edge = self.steps(edge, path)
        self.cb.on_edge_trained(edge, rec, EdgeFiles(tensors, out.states, out.log))
        self.reach[edge.key] = out.states
        self.policies[edge.key] = out.policy
        self.keys[edge.key] = key
        gone = self.m.edges.get(edge.key)
        if gone is not None and gone.status == SUPERSEDED:  # its steps were spent
            self.m.method_data.setdefault("superseded", []).append({
                "edge": edge.key, "start_path": gone.start_path, "successes": gone.successes,
                "env_steps": gone.env_steps, "reused_env_steps": gone.reused_env_steps})  # fmt: skip
        self.m.edges[edge.key] = rec
        count_env_steps(self.m)
        self.cb.on_checkpoint(self.m)
        self.cb.on_edge_end(edge, rec)
        return rec.estimate

    def record(
        self, edge: Edge, path_keys: list[str], n_start: int, out: TrainedEdge, arch: dict
    ) -> EdgeRecord:
        key, n, succ = edge.key, self.b.task.train.estimate_episodes, out.successes
        lo, hi = wilson_interval(succ, n)
        return EdgeRecord(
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
            train_env_steps=int(out.train_env_steps),
            estimate_env_steps=int(out.estimate_env_steps),
            env_steps=int(out.train_env_steps + out.estimate_env_steps),
            iterations=len(out.log),
            wall_s=round(out.wall_s, 3),
            start_path=path_keys,
            start_states=n_start,
            retries=out.retries or [],
            reached_states=len(out.states),
            architecture=arch,
            weights=layout.edge_weights(key),
            weights_sha256="",  # filled by the saver
            states=layout.edge_states(key),
            states_sha256="",
            log=layout.edge_log(key),
            stop=out.stop,
            stop_rule=out.stop_rule.value if out.stop_rule is not None else "",
            reused_env_steps=int(out.reused_env_steps),
        )


class DiRL(MethodBase):
    """The DiRL method (see the module docstring)."""

    name = "dirl"

    def check(self, bound: Bound) -> None:
        """Refuse a learner that cannot drive the world's actions (before a run)."""
        if bound.task.train.algo == "dqn" and not has_discrete_actions(bound.sim):
            raise TrainingError(
                f"{bound.task.path}: `train.algo: dqn` learns worlds with Discrete actions; "
                f"the actions of env `{bound.task.env.name}` are continuous: use "
                "`train.algo: ars` or `td3`"
            )

    def train(self, ctx: TrainContext) -> RunManifest:
        b, m, cb = ctx.bound, ctx.manifest, ctx.callback
        trainer = _EdgeTrainer(ctx)
        m.start_mode = "restore" if b.sim.can_restore else "replay"
        count_env_steps(m)
        cb.on_checkpoint(m)
        cb.on_start(ctx.run_dir, b.graph, m.done_edges())
        t0 = time.perf_counter()
        try:
            result = search(b.graph, trainer.edge_probability, _Events(cb), trainer.prefetch)
            # retried before failing; a path below train.path_target: its weak edge retried
            while (not result.found and trainer.retry_given_up()) or (
                result.found and trainer.retry_weak(result.edges)
            ):
                result = search(b.graph, trainer.edge_probability, _Events(cb), trainer.prefetch)
        except BaseException:
            if trainer.pool is not None:
                trainer.pool.close(abort=True)
            raise
        if trainer.pool is not None:
            trainer.pool.close()
        m.search_wall_s = round(time.perf_counter() - t0, 3)
        count_env_steps(m)
        m.processed = result.processed
        if not result.found:
            m.status = "failed"
            m.path = None
            cb.on_checkpoint(m)
            cb.on_finish(m)
            failed = ", ".join(
                f"{k} (p = {r.estimate:.3f}, {r.successes}/{r.episodes}"
                + (
                    f"; tried {len(r.retries) + 1} times, each retry with a fresh seed"
                    if r.retries
                    else ""
                )
                + (
                    f"; not trained: {r.stop[len('not trained: ') :]}"
                    if r.stop.startswith("not trained")
                    else ""
                )
                + ")"
                for k, r in m.edges.items()
            )
            from dirl_cli.methods.diagnose import Hooks, explain_failure

            why = explain_failure(
                b,
                m,
                ctx.run_dir,
                Hooks(edge_task, partial(load_edge_policy, algo=b.task.train.algo)),
            )
            raise TrainingError(
                f"no path to a final vertex: every route has an edge estimated at 0. Edges trained: {failed}. "
                f"The run is saved in {ctx.run_dir}." + (f"\n{why}" if why else "")
            )
        m.status = "complete"
        m.path = result.path
        m.path_edges = [e.key for e in result.edges]
        m.path_lower_bound = result.lower_bound
        cb.on_checkpoint(m)
        policy = PathRollout(
            [trainer.policies[k] for k in m.path_edges],
            [b.pred_fn(b.graph.region(v)) for v in m.path[1:]],
            b.sim.act_dim,
        )
        cb.on_curve(self.curve_point(ctx, m, policy))
        cb.on_finish(m)
        return m

    def curve_point(self, ctx: TrainContext, m: RunManifest, policy: PathRollout) -> dict[str, Any]:
        """DiRL's learning-curve row: the path policy's success measured on the task's
        ``eval.episodes`` fresh rollouts of its eval horizon, judged by the spec's monitor,
        at the env steps of the whole search. The lazy search has a complete path only
        when it ends, so a run has one point; a curve is one run per budget k (the
        paper's way). These rollouts choose nothing and are not counted in env steps."""
        from dirl_cli.task.rollouts import curve_row, default_horizon, eval_rng, judged

        b = ctx.bound
        n = b.task.eval.episodes
        # the rollouts of `dirl eval RUN` (its --seed 0), which then reuses this row
        steps = {k: r.steps_per_edge for k, r in m.edges.items() if r.steps_per_edge}
        ok, reached, horizon = judged(b, policy, n, eval_rng(0), default_horizon(b, steps))
        reused = [r for r in m.edges.values() if r.reused_env_steps]
        warm = (  # a run that reused store edges: its env steps count them at their cost
            {"trained_env_steps": m.trained_env_steps, "reused_edges": len(reused)}
            if reused
            else {}
        )
        return curve_row(
            m.total_env_steps,
            int(ok.sum()),
            n,
            m.search_wall_s,
            horizon=horizon,
            path_lower_bound=m.path_lower_bound,
            eval_seed=0,
            stage_reached=np.bincount(reached, minlength=len(m.path_edges) + 1).tolist(),
            **warm,
        )

    def verify(self, run_dir: Path, manifest: RunManifest, bound: Bound) -> None:
        """Check every saved edge's weights and states (CheckpointError naming the file), and
        that the run's graph is the one its task binds to (its edges split into the same legs,
        :mod:`dirl_cli.task.legs`)."""
        from dirl_cli.core.errors import CheckpointError

        if manifest.graph and manifest.graph != bound.graph.to_json():
            raise CheckpointError(
                f"{run_dir}/manifest.json: the run's graph splits its edges into other legs than "
                "this dirl does for its task (trained by another version); evaluate it with "
                "that version, or train the task again in a new run"
            )
        for rec in manifest.edges.values():
            if rec.done:
                load_edge_policy(run_dir, rec, bound.sim, algo=bound.task.train.algo)
                load_edge_states(run_dir, rec, bound.sim)

    def path_policies(self, policy: PathRollout) -> list[Any]:
        return list(policy.policies)

    def load_policy(self, run_dir: Path, manifest: RunManifest, bound: Bound) -> PathRollout:
        keys = manifest.path_edges or []
        algo = bound.task.train.algo
        policies = [
            load_edge_policy(run_dir, manifest.edges[k], bound.sim, algo=algo) for k in keys
        ]
        targets = [bound.pred_fn(bound.graph.region(v)) for v in (manifest.path or [])[1:]]
        return PathRollout(policies, targets, bound.sim.act_dim)
