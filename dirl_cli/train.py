"""``dirl train``: DiRL end to end, with a run directory that survives interrupts.

The pipeline: task -> abstract graph -> predicates bound to the env -> the lazy Dijkstra
search (``planning.dijkstra``), whose ``edge_probability`` here trains the edge's policy
from the states the best path to its source reached, estimates its success on fresh
rollouts, and writes everything to the run directory before the search goes on.

Determinism: every edge's random generator is derived from (seed, src, dst), and its start
states from the (deterministic) best path to its source, so an interrupted run resumed
with ``--resume`` yields the same policies as an uninterrupted one.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from dirl_cli import checkpoint as ck
from dirl_cli.config import TaskConfig, load_task
from dirl_cli.dataclass_yaml import to_plain
from dirl_cli.envs.edge import EdgeTask, EdgeVecEnv
from dirl_cli.envs.registry import make_sim, predicate_registry
from dirl_cli.errors import CheckpointError, DirlError, TrainingError
from dirl_cli.graph import AbstractGraph, Always, Edge, build_graph
from dirl_cli.planning.dijkstra import SearchEvents, search
from dirl_cli.predicates.bind import bind_atoms, check_spec, compile_pred
from dirl_cli.spec.printer import to_text
from dirl_cli.stats import wilson_interval

INITIAL_POOL = 5000  # start states drawn from the env's initial distribution


class TrainCallback:
    """Progress hooks; the CLI's rich display implements them. All are no-ops here."""

    def on_start(self, run_dir: Path, graph: AbstractGraph, resumed: int) -> None: ...

    def on_vertex(self, u: int, cost: float, queue: list[int]) -> None: ...

    def on_edge_start(self, edge: Edge, budget: int, cached: bool) -> None: ...

    def on_iteration(self, edge: Edge, info: dict[str, Any]) -> None: ...

    def on_edge_end(self, edge: Edge, record: dict[str, Any]) -> None: ...

    def on_finish(self, manifest: dict[str, Any]) -> None: ...


@dataclass
class Bound:
    """A task bound to its environment: graph, compiled predicates and a simulator."""

    task: TaskConfig
    graph: AbstractGraph
    fns: dict
    sim: Any

    def pred_fn(self, pred):
        return compile_pred(pred, self.fns)

    def edge_task(self, edge: Edge, start_states: np.ndarray) -> EdgeTask:
        s = edge.safety
        first, second = (s.pred, None) if isinstance(s, Always) else (s.first, s.second)
        return EdgeTask(
            sim=self.sim,
            start_states=start_states,
            target=self.pred_fn(self.graph.target(edge)),
            safe_first=self.pred_fn(first),
            safe_second=None if second is None else self.pred_fn(second),
            horizon=self.task.train.steps_per_edge,
            needs_step=edge.src != self.graph.initial,
            violation_penalty=self.task.train.violation_penalty,
            name=edge.key,
        )


def bind_task(task: TaskConfig, **sim_kwargs: Any) -> Bound:
    """Check every atom against the env's predicates, then build graph, functions and sim."""
    registry = predicate_registry(task.env)
    problems = check_spec(
        task.spec, registry, task.env, path=task.spec_path, source=task.spec_source
    )
    if problems:
        raise problems[0]
    graph = build_graph(task.spec)
    fns = bind_atoms(task.spec, registry, task.env)
    sim = make_sim(task.env, **sim_kwargs)
    return Bound(task, graph, fns, sim)


def edge_rng(seed: int, edge: Edge, purpose: int) -> np.random.Generator:
    """Independent, order-free random streams: (seed, src, dst, purpose)."""
    return np.random.default_rng([seed, edge.src, edge.dst, purpose])


def learner_fn(algo: str):
    if algo == "ars":
        from dirl_cli.algos.ars import learn
    elif algo == "td3":
        from dirl_cli.algos.td3 import learn
    else:  # pragma: no cover - validated by the config
        raise DirlError(f"unknown algorithm {algo!r}")
    return learn


def estimate(
    task: EdgeTask, policy, episodes: int, rng: np.random.Generator, batch: int | None = None
):
    """Success of ``policy`` on ``episodes`` fresh rollouts: (successes, steps, reached states)."""
    batch = batch or episodes
    successes, steps, reached = 0, 0, []
    left = episodes
    while left > 0:
        n = min(batch, left)
        env = EdgeVecEnv(task, n)
        obs = env.reset(rng)
        while not env.done.all():
            obs, _, _, _ = env.step(policy.act(obs))
        successes += int(env.success.sum())
        steps += env.steps_taken
        if env.success.any():
            reached.append(task.sim.get_states()[env.success])
        left -= n
    states = np.concatenate(reached) if reached else np.zeros((0, task.sim.state_dim))
    return successes, steps, states


def default_run_dir(task: TaskConfig) -> Path:
    return Path("runs") / f"{task.name}-{datetime.now().strftime('%Y%m%d-%H%M%S')}"


def _resolved_task_yaml(task: TaskConfig) -> str:
    res = task.resolved()
    doc = {
        "name": res["name"],
        "env": "env.yaml",
        "spec": task.spec_text,
        **({"predicates": res["predicates"]} if res["predicates"] else {}),
        "train": res["train"],
        "eval": res["eval"],
        "seed": task.seed,
    }
    header = f"# resolved from {task.path} by dirl; `dirl train --resume` reads this file\n"
    return header + yaml.safe_dump(doc, sort_keys=False)


def _env_yaml(task: TaskConfig) -> str:
    return task.env_path.read_text(encoding="utf-8")


class _Trainer:
    def __init__(
        self,
        bound: Bound,
        run_dir: Path,
        manifest: dict[str, Any],
        callback: TrainCallback,
        batch: int | None,
    ):
        self.b = bound
        self.run_dir = run_dir
        self.m = manifest
        self.cb = callback
        self.batch = batch
        self.reach: dict[str, np.ndarray] = {}
        self.policies: dict[str, Any] = {}  # edge key -> policy; replay mode re-runs the path's
        task = bound.task
        rng = np.random.default_rng([task.seed, 1 << 20])
        self.initial_pool = bound.sim.initial_states(INITIAL_POOL, rng)
        self.learn = learner_fn(task.train.algo)

    def save_manifest(self) -> None:
        ck.write_json(self.run_dir / "manifest.json", self.m)

    def start_states(self, path: list[Edge]) -> np.ndarray:
        if not path:
            return self.initial_pool
        return self.reach[path[-1].key]

    def cached(self, edge: Edge, path_keys: list[str]) -> dict[str, Any] | None:
        rec = self.m["edges"].get(edge.key)
        if not rec or rec.get("status") != "done" or rec.get("start_path") != path_keys:
            return None
        try:
            states = ck.load_array(self.run_dir / rec["states"], rec["states_sha256"])
            ck.load_tensors(self.run_dir / rec["weights"], rec["weights_sha256"])
        except (CheckpointError, KeyError, TypeError, ValueError):
            return None  # damaged: retrain this edge
        self.reach[edge.key] = states
        return rec

    def replay_prefix(self, path: list[Edge]):
        """Where states cannot be restored: reach the end of ``path`` by re-running its policies."""
        from dirl_cli.algos.nets import MLPPolicy
        from dirl_cli.planning.replay import ReplayPrefix

        for e in path:
            if e.key not in self.policies:  # trained before a --resume
                rec = self.m["edges"][e.key]
                tensors = ck.load_tensors(self.run_dir / rec["weights"], rec["weights_sha256"])
                self.policies[e.key] = MLPPolicy.from_state(tensors, rec["architecture"])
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
            return rec["estimate"]
        task, cfg = self.b.task, self.b.task.train
        start = self.start_states(path)
        etask = self.b.edge_task(edge, start)
        if path and not self.b.sim.can_restore:  # replay mode: drive the sim to the source
            etask.prefix = self.replay_prefix(path)
        self.cb.on_edge_start(edge, cfg.episodes_per_edge, False)
        t0 = time.perf_counter()

        def on_iter(info: dict[str, Any]):
            self.cb.on_iteration(edge, info)
            return None

        result = self.learn(
            etask,
            self.b.task.learner,
            edge_rng(task.seed, edge, 0),
            on_iter,
            episodes=cfg.episodes_per_edge,
        )
        succ, est_steps, states = estimate(
            etask, result.policy, cfg.estimate_episodes, edge_rng(task.seed, edge, 1), self.batch
        )
        wall = time.perf_counter() - t0
        tensors, arch = result.policy.to_state()
        key = edge.key
        wsha = ck.save_tensors(self.run_dir / "edges" / f"{key}.pt", tensors)
        ssha = ck.save_array(self.run_dir / "states" / f"{key}.npy", states)
        log_text = "".join(__import__("json").dumps(row) + "\n" for row in result.log)
        ck.atomic_write_text(self.run_dir / "logs" / f"{key}.jsonl", log_text)
        n = cfg.estimate_episodes
        lo, hi = wilson_interval(succ, n)
        rec = {
            "status": "done",
            "src": edge.src,
            "dst": edge.dst,
            "target": to_text(self.b.graph.target(edge)),
            "safety": edge.safety.text(),
            "estimate": succ / n,
            "successes": succ,
            "episodes": n,
            "ci95": [lo, hi],
            "cost": 0.0 - math.log(succ / n) if succ else None,  # never -0.0
            "train_env_steps": int(result.env_steps),
            "estimate_env_steps": int(est_steps),
            "env_steps": int(result.env_steps + est_steps),
            "iterations": len(result.log),
            "wall_s": round(wall, 3),
            "start_path": path_keys,
            "start_states": len(start),
            "reached_states": len(states),
            "architecture": arch,
            "weights": f"edges/{key}.pt",
            "weights_sha256": wsha,
            "states": f"states/{key}.npy",
            "states_sha256": ssha,
            "log": f"logs/{key}.jsonl",
        }
        self.reach[key] = states
        self.policies[key] = result.policy
        self.m["edges"][key] = rec
        self.m["total_env_steps"] = sum(r["env_steps"] for r in self.m["edges"].values())
        self.save_manifest()
        self.cb.on_edge_end(edge, rec)
        return rec["estimate"]


class _Events(SearchEvents):
    def __init__(self, cb: TrainCallback):
        self.cb = cb

    def vertex_popped(self, u, cost, path, queue):
        self.cb.on_vertex(u, cost, list(queue))


def new_manifest(task: TaskConfig, graph: AbstractGraph) -> dict[str, Any]:
    return {
        "format": ck.FORMAT,
        "name": task.name,
        "status": "running",
        "created": datetime.now().isoformat(timespec="seconds"),
        "spec": task.spec_text,
        "config": task.resolved(),
        "env": {"kind": task.env.kind, **to_plain(task.env)},
        "graph": graph.to_json(),
        "versions": ck.versions(),
        "seed": task.seed,
        "edges": {},
        "path": None,
        "total_env_steps": 0,
    }


def override(
    task: TaskConfig, *, seed: int | None = None, episodes_per_edge: int | None = None
) -> TaskConfig:
    if seed is not None:
        if seed < 0:
            raise DirlError("--seed must be a non-negative integer")
        task = dataclasses.replace(task, seed=seed)
    if episodes_per_edge is not None:
        if episodes_per_edge < 1:
            raise DirlError("--episodes-per-edge must be at least 1")
        task = dataclasses.replace(
            task, train=dataclasses.replace(task.train, episodes_per_edge=episodes_per_edge)
        )
    return task


def load_run_task(run_dir: Path) -> TaskConfig:
    """The resolved task saved in a run directory."""
    tpath = run_dir / "task.yaml"
    if not tpath.is_file() or not (run_dir / "env.yaml").is_file():
        raise CheckpointError(
            f"{run_dir}: task.yaml or env.yaml is missing; the run directory is damaged"
        )
    try:
        return load_task(tpath)
    except DirlError as e:
        raise CheckpointError(f"{run_dir}: the saved task does not load: {e}") from None


def train(
    task: TaskConfig | None = None,
    run_dir: Path | None = None,
    *,
    resume: bool = False,
    callback: TrainCallback | None = None,
    estimate_batch: int | None = None,
) -> dict[str, Any]:
    """Train (or resume) a run; returns the final manifest. Raises TrainingError if no path."""
    cb = callback or TrainCallback()
    if resume:
        assert run_dir is not None
        manifest = ck.read_manifest(run_dir)
        task = load_run_task(run_dir)
    else:
        assert task is not None
        run_dir = run_dir or default_run_dir(task)
        if (run_dir / "manifest.json").exists():
            raise DirlError(
                f"{run_dir} already holds a run; use `--resume {run_dir}` or another --out"
            )
        manifest = None
        run_dir.mkdir(parents=True, exist_ok=True)
    with ck.run_lock(run_dir):
        if manifest is None and (run_dir / "manifest.json").exists():  # another run won the race
            raise DirlError(
                f"{run_dir} already holds a run; use `--resume {run_dir}` or another --out"
            )
        return _train(task, run_dir, manifest, cb, estimate_batch)


def _train(task, run_dir: Path, manifest, cb: TrainCallback, estimate_batch) -> dict[str, Any]:
    bound = bind_task(task)
    if manifest is None:
        ck.atomic_write_text(run_dir / "task.yaml", _resolved_task_yaml(task))
        ck.atomic_write_text(run_dir / "env.yaml", _env_yaml(task))
        manifest = new_manifest(task, bound.graph)
    elif manifest["graph"] != bound.graph.to_json():
        raise CheckpointError(
            f"{run_dir}: the manifest's graph does not match its task.yaml; the run is damaged"
        )
    trainer = _Trainer(bound, run_dir, manifest, cb, estimate_batch)
    manifest["status"] = "running"
    manifest["start_mode"] = "restore" if bound.sim.can_restore else "replay"
    trainer.save_manifest()
    cb.on_start(
        run_dir,
        bound.graph,
        sum(1 for r in manifest["edges"].values() if r.get("status") == "done"),
    )
    t0 = time.perf_counter()
    try:
        result = search(bound.graph, trainer.edge_probability, _Events(cb))
    except KeyboardInterrupt:
        manifest["status"] = "interrupted"
        trainer.save_manifest()
        raise
    except Exception:
        manifest["status"] = "crashed"  # saved edges stay usable by --resume
        trainer.save_manifest()
        raise
    finally:
        bound.sim.close()
    manifest["search_wall_s"] = round(time.perf_counter() - t0, 3)
    manifest["total_env_steps"] = sum(r["env_steps"] for r in manifest["edges"].values())
    manifest["processed"] = result.processed
    if not result.found:
        manifest["status"] = "failed"
        manifest["path"] = None
        trainer.save_manifest()
        cb.on_finish(manifest)
        failed = ", ".join(
            f"{k} (p = {r['estimate']:.3f}, {r['successes']}/{r['episodes']})"
            for k, r in manifest["edges"].items()
        )
        from dirl_cli.diagnose import explain_failure

        why = explain_failure(bound, manifest, run_dir)
        raise TrainingError(
            f"no path to a final vertex: every route has an edge estimated at 0. Edges trained: {failed}. "
            f"The run is saved in {run_dir}." + (f"\n{why}" if why else "")
        )
    manifest["status"] = "complete"
    manifest["path"] = result.path
    manifest["path_edges"] = [e.key for e in result.edges]
    manifest["path_lower_bound"] = result.lower_bound
    trainer.save_manifest()
    cb.on_finish(manifest)
    return manifest
