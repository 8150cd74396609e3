"""What SPECTRL and TLTL share as methods: settings, horizon, run directory, resume.

Both learn one policy with ARS on whole-rollout rewards (:mod:`dirl_cli.algos.rollout_ars`)
on episodes of H = m d + c steps (m the edge horizon, d the most edges on a path of the
spec's abstract graph, c a buffer: the reference code's rule). They differ only in the
product task (SPECTRL: the task monitor; TLTL: the robustness), made by the subclass.

Run directory: ``policy/final.safetensors`` (the returned policy: the best evaluated one,
by success then mean score), and, after every evaluation, ``policy/resume.safetensors``
(the current parameters, the input statistics and the best policy so far) with the rest
of the learner's state (iteration, env steps, the generator's state, the curve so far) in
``manifest.method_data["resume"]``. Resume goes on from the last evaluation exactly as an
uninterrupted run would (the iterations since it are run again, the same ones).

Steps: every simulated step of training rollouts and of the curve's evaluations (which
select the returned policy) is counted, as DiRL counts its estimate rollouts. Each
evaluation is a curve row (env steps so far, success of the current policy on
``eval_episodes`` fresh rollouts of H steps judged by the spec's Boolean monitor).
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dirl_cli.algos.rollout_ars import (
    MAX_ITERATIONS,
    HeadMLP,
    LearnState,
    ProductPolicy,
    RolloutARSConfig,
    learn_rollouts,
)
from dirl_cli.core.errors import CheckpointError
from dirl_cli.core.stats import wilson_interval
from dirl_cli.graph.abstract import AbstractGraph
from dirl_cli.methods.base import MethodBase, TrainContext
from dirl_cli.run import checkpoint as ck
from dirl_cli.run import layout
from dirl_cli.run.record import RunManifest
from dirl_cli.run.tensorcheck import check_tensors
from dirl_cli.task.method_config import RolloutMethodConfig

if TYPE_CHECKING:  # annotations only: a method module never imports the binding layer
    from dirl_cli.task.bind import Bound

FINAL = layout.FINAL_POLICY
RESUME = layout.RESUME_POLICY

# the reference code's ARS iterations per paper task (env, task file stem)
PAPER_ITERATIONS: dict[tuple[str, str], int] = {
    **{("rooms9", f"phi{i + 1}"): it for i, it in enumerate((1000, 1000, 1500, 1000, 1000))},
    **{
        (world, f"phi{i + 1}"): it
        for world in ("rooms16-open", "rooms16-blocked")  # the reference runs both alike
        for i, it in enumerate((1500, 1000, 1500, 1500, 1000))
    },
}


def longest_path(graph: AbstractGraph) -> int:
    """d: the most edges on a path from the initial vertex to a final one."""
    depth = {graph.initial: 0}
    for u in graph.topological():
        for e in graph.outgoing(u):
            if u in depth:
                depth[e.dst] = max(depth.get(e.dst, 0), depth[u] + 1)
    return max(depth.get(f, 0) for f in graph.finals)


def paper_key(bound: Bound) -> tuple[str, str]:
    return (bound.task.env.name, Path(bound.task.path).stem)


def horizon_of(cfg: RolloutMethodConfig, bound: Bound) -> int:
    """H = m d + c (or the configured H)."""
    if cfg.horizon is not None:
        return cfg.horizon
    c = cfg.buffer
    if c is None:
        c = 10 if paper_key(bound) == ("rooms9", "phi1") else 30
    return cfg.edge_horizon * longest_path(bound.graph) + c


def ars_config(cfg: RolloutMethodConfig, bound: Bound) -> RolloutARSConfig:
    cfg = cfg.resolved(paper_key(bound))
    iterations = cfg.iterations
    if iterations is None:
        iterations = (
            MAX_ITERATIONS
            if cfg.env_steps is not None
            else PAPER_ITERATIONS.get(paper_key(bound), 1000)
        )
    return replace(cfg, iterations=iterations, hidden=tuple(cfg.hidden))


def _net_tensors(prefix: str, net: HeadMLP) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    arrays, arch = net.to_arrays()
    return {f"{prefix}.{k}": v for k, v in arrays.items()}, arch


def _check_param_shapes(params: list[np.ndarray], mean: Any, m2: Any) -> None:
    """ARS's flat parameters are (weight (heads, in, out), bias (heads, out)) pairs, each
    layer's input the last one's output, and the input statistics one per input."""
    if not params or len(params) % 2 or params[0].ndim != 3:
        raise ValueError("the parameters are not weight and bias pairs")
    width = params[0].shape[1]
    for w, b in zip(params[::2], params[1::2], strict=True):
        heads = params[0].shape[0]
        if w.ndim != 3 or w.shape[:2] != (heads, width) or b.shape != (heads, w.shape[2]):
            raise ValueError(f"a layer has shapes {w.shape}, {b.shape}")
        width = w.shape[2]
    if np.shape(mean) != (params[0].shape[1],) or np.shape(m2) != np.shape(mean):
        raise ValueError("the input statistics do not match the input width")


def _net_from(tensors: dict[str, Any], prefix: str, arch: dict[str, Any]) -> HeadMLP:
    n = len(prefix) + 1
    return HeadMLP.from_arrays(
        {k[n:]: v for k, v in tensors.items() if k.startswith(prefix + ".")}, arch
    )


class RolloutMethod(MethodBase):
    """A method that learns one :class:`ProductPolicy` (subclasses: SPECTRL, TLTL)."""

    name = ""
    config_cls: type = RolloutMethodConfig

    def product_task(self, cfg: Any, bound: Bound, horizon: int) -> Any:  # pragma: no cover
        raise NotImplementedError

    def settings(self, bound: Bound) -> Any:
        cfg = bound.task.method_config
        return cfg if isinstance(cfg, self.config_cls) else self.config_cls()

    def train(self, ctx: TrainContext) -> RunManifest:
        b, m, cb, run_dir = ctx.bound, ctx.manifest, ctx.callback, ctx.run_dir
        cfg = self.settings(b)
        horizon = horizon_of(cfg, b)
        ars = ars_config(cfg, b)
        task = self.product_task(cfg, b, horizon)
        rng = np.random.default_rng([b.task.seed, 11])
        resume = self._resume_state(run_dir, m, b) if "resume" in m.method_data else None
        m.start_mode = "restore"
        m.method_data.update(
            horizon=horizon, iterations=ars.iterations, env_steps_budget=cfg.env_steps
        )
        cb.on_checkpoint(m)
        cb.on_start(run_dir, b.graph, 0)
        t0 = time.perf_counter()
        wall0 = float(m.method_data.get("wall_s", 0.0))

        def on_eval(point: dict[str, Any], st: LearnState) -> None:
            wall = round(wall0 + time.perf_counter() - t0, 3)
            lo, hi = wilson_interval(point["successes"], point["episodes"])
            tensors: dict[str, np.ndarray] = {f"params.{i}": p for i, p in enumerate(st.params)}
            tensors |= {"stat.mean": st.stat_mean, "stat.m2": st.stat_m2}
            best_arch = None
            if st.best is not None:
                bt, best_arch = _net_tensors("best", st.best)
                tensors |= bt
            m.method_data["resume"] = {
                "file": RESUME,
                "sha256": cb_save(cb, RESUME, tensors),
                "iteration": st.iteration,
                "env_steps": st.env_steps,
                "stat_count": st.stat_count,
                "rng_state": st.rng_state,
                "best_key": list(st.best_key) if st.best_key is not None else None,
                "best_arch": best_arch,
                "curve": st.curve,
                "params": len(st.params),
            }
            m.method_data["wall_s"] = wall
            m.total_env_steps = st.env_steps
            cb.on_checkpoint(m)  # the state to resume from first, then the curve row
            cb.on_curve(
                {
                    "env_steps": point["env_steps"],
                    "success": point["success"],
                    "episodes": point["episodes"],
                    "ci95": [lo, hi],
                    "wall_s": wall,
                    "iteration": point["iteration"],
                    "mean_return": point["mean_return"],
                }
            )

        res = learn_rollouts(
            task,
            ars,
            rng,
            judge_fns=b.fns,
            resume=resume,
            on_eval=on_eval,
            max_env_steps=cfg.env_steps,
        )
        if not res.curve:
            from dirl_cli.core.errors import TrainingError

            raise TrainingError(
                f"{self.name}: the budget of {cfg.env_steps:,} env steps is smaller than one "
                f"iteration and its evaluation ({2 * ars.directions * horizon + ars.eval_episodes * horizon:,})"
            )
        tensors, arch = _net_tensors("net", res.policy.net)
        m.method_data["final"] = {
            "file": FINAL,
            "sha256": cb_save(cb, FINAL, tensors),
            "architecture": arch,
        }
        m.method_data["wall_s"] = round(wall0 + time.perf_counter() - t0, 3)
        m.total_env_steps = res.env_steps
        m.status = "complete"
        cb.on_checkpoint(m)
        cb.on_finish(m)
        return m

    # loading -------------------------------------------------------------------------

    def _tensors(self, run_dir: Path, entry: Any, what: str) -> dict[str, Any]:
        want = FINAL if what == "final" else RESUME
        if (
            not isinstance(entry, dict)
            or not isinstance(entry.get("sha256"), str)
            or entry.get("file") != want
        ):
            raise CheckpointError(f"{run_dir}/manifest.json: `method_data.{what}` is damaged")
        path = layout.run_path(run_dir, want)
        return check_tensors(path, ck.load_tensors(path, entry["sha256"]))

    def _resume_state(self, run_dir: Path, m: RunManifest, b: Bound) -> LearnState:
        d = m.method_data["resume"]
        t = self._tensors(run_dir, d, "resume")
        try:
            params = [
                np.asarray(t[f"params.{i}"], dtype=np.float64) for i in range(int(d["params"]))
            ]
            best = _net_from(t, "best", d["best_arch"]) if d.get("best_arch") else None
            _check_param_shapes(params, t["stat.mean"], t["stat.m2"])
            return LearnState(
                int(d["iteration"]),
                int(d["env_steps"]),
                params,
                int(d["stat_count"]),
                np.asarray(t["stat.mean"], dtype=np.float64),
                np.asarray(t["stat.m2"], dtype=np.float64),
                d["rng_state"],
                tuple(d["best_key"]) if d.get("best_key") else None,
                best,
                list(d["curve"]),
            )
        except (KeyError, ValueError, TypeError) as e:
            raise CheckpointError(
                f"{run_dir}/{RESUME}: the saved learner state is damaged ({e})"
            ) from None

    def verify(self, run_dir: Path, manifest: RunManifest, bound: Bound) -> None:
        if "resume" in manifest.method_data and not manifest.complete:
            self._resume_state(run_dir, manifest, bound)

    def load_policy(self, run_dir: Path, manifest: RunManifest, bound: Bound) -> ProductPolicy:
        d = manifest.method_data.get("final")
        t = self._tensors(run_dir, d, "final")
        try:
            net = _net_from(t, "net", d["architecture"])
        except (KeyError, ValueError, TypeError) as e:
            raise CheckpointError(f"{run_dir}/{FINAL}: the policy is damaged ({e})") from None
        cfg = self.settings(bound)
        horizon = int(manifest.method_data.get("horizon", horizon_of(cfg, bound)))
        task = self.product_task(cfg, bound, horizon)
        out_dim = bound.sim.act_dim + task.extra_dim
        if (
            net.weights[0].shape[:2] != (task.heads, task.in_dim)
            or net.weights[-1].shape[2] != out_dim
            or net.act_low.shape != (bound.sim.act_dim,)
            or net.act_high.shape != (bound.sim.act_dim,)
        ):
            raise CheckpointError(f"{run_dir}/{FINAL}: the policy does not fit the task's inputs")
        return ProductPolicy(net, task)


def cb_save(cb: Any, rel: str, tensors: dict[str, np.ndarray]) -> str:
    """Save ``tensors`` at ``rel`` in the run through the callbacks' saver; its sha256."""
    hashes: dict[str, str] = {}
    cb.on_tensors(rel, tensors, hashes)
    if rel not in hashes:
        raise RuntimeError("no RunSaver among the callbacks saved the policy")
    return hashes[rel]
