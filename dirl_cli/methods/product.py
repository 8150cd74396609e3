"""What the reward-machine methods (QRM, CRM, HRM) share: the machine of the task, the
episode horizon, curve points judged by the spec's monitor, and a resumable training loop.

The machine is compiled from the spec (:mod:`dirl_cli.rm`) and stepped on the simulator's
observations. Training episodes start from the env's start distribution and last at most
H = m * d + c steps (the reference code's rule: d = letters from the initial machine
state to the terminal one, m = 20, c = 30), ending early when the machine is terminal or in the
sink. Every simulated step counts towards the budget ``env_steps``; counterfactual or
option copies of an experience do not, and neither do the curve's evaluation rollouts.

Every ``eval_every`` env steps (at the end of the episode that crosses the mark) the
current greedy policy is rolled out ``eval_episodes`` times from the start distribution
for the task's eval horizon, each rollout judged by the spec's Boolean monitor (as
``dirl eval`` does), and the point (env_steps, success) goes to ``curve.jsonl``. At the same
moment the learner's whole state is saved (networks, optimiser moments, replay buffer,
generators), so ``dirl train --resume`` continues exactly where the last point was taken.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from dirl_cli.core.errors import CheckpointError, TrainingError
from dirl_cli.methods.base import TrainContext
from dirl_cli.rm import RewardMachine, compile_machine
from dirl_cli.rm.step import MachineStepper
from dirl_cli.run import checkpoint as ck
from dirl_cli.run import layout
from dirl_cli.run.callbacks import RunFiles
from dirl_cli.run.record import RunManifest
from dirl_cli.run.tensorcheck import check_tensors
from dirl_cli.task.method_config import RMConfig

if TYPE_CHECKING:  # annotations only: a method module never imports the binding layer
    from dirl_cli.task.bind import Bound

CHECKPOINT = layout.CHECKPOINT
POLICY = layout.FINAL_POLICY


def task_machine(bound: Bound) -> tuple[RewardMachine, MachineStepper]:
    """The task's compiled machine, with its violation penalty, and its stepper; a spec no
    trajectory satisfies is an error."""
    cfg = bound.task.method_config
    task = bound.task
    machine = compile_machine(
        task.spec,
        progress_reward=getattr(cfg, "progress_reward", 1.0),
        path=task.spec_path,
        source=task.spec_source,
    )
    if machine.terminal is None or machine.distance[machine.initial] is None:
        raise TrainingError("no trajectory satisfies the specification; there is nothing to learn")
    if isinstance(cfg, RMConfig):
        machine = replace(machine, sink_reward=violation_penalty(machine, cfg, bound.task.env))
    return machine, MachineStepper(machine, bound.fns)


def check_replay_size(
    bound: Bound, cfg: RMConfig, method: str, copies: int, copies_are: str, inputs: int
) -> None:
    """Refuse settings whose replay buffer or training batch, scaled by ``copies``
    experiences per real step (CRM: the live machine states; HRM: the options), would need
    more than :data:`~dirl_cli.core.limits.ARRAY_BUDGET` in one array, before anything is
    allocated; ``inputs``: the coordinates the learner's input adds to the observation
    (the machine state's one-hot, or the option's)."""
    from dirl_cli.core.limits import ARRAY_BUDGET, gib

    sim = bound.sim
    row = 2 * (sim.obs_dim + inputs) + sim.act_dim + 2  # float32 (obs, act, rew, next, term)
    for name, n, extra in (
        ("buffer_size", cfg.buffer_size, 0),
        ("batch_size", cfg.batch_size, 4 * sum(cfg.hidden)),  # and each layer's activations
    ):
        need = n * copies * (row + extra) * 4
        if need > ARRAY_BUDGET:
            raise TrainingError(
                f"{bound.task.path}: {method} keeps `train.{method}.{name}` x {copies_are} ="
                f" {n:,} x {copies:,} = {n * copies:,} rows of {row + extra} float32 in one"
                f" array, {gib(need)}; at most {gib(ARRAY_BUDGET)}: lower `{name}`"
            )


def loop_reward_bound(cfg: RMConfig, env: Any) -> float:
    """B: ``cfg.loop_reward_bound``, else the world's bound on every atom's value (its
    :class:`~dirl_cli.envs.abilities.ValueBound`; rooms: the grid's L1 extent), so every
    loop reward lies in [-B, B], else 10."""
    if cfg.loop_reward_bound is not None:
        return float(cfg.loop_reward_bound)
    from dirl_cli.envs.abilities import ValueBound, get

    bound = get(env, ValueBound)
    return 10.0 if bound is None else float(bound.atom_bound())


def auto_violation_penalty(
    machine: RewardMachine, horizon: int, gamma: float, bound: float
) -> float:
    """The sink reward P below which no episode of at most ``horizon`` rewards that ends in
    the sink has a higher discounted return than one that ends in the terminal state, when
    every loop (and live loss) reward lies in [-bound, bound]:

    a satisfying episode earns at least -bound * G (G = sum of gamma^t over the horizon); a
    violating one at most bound * G + K * progress_reward (K: the machine's progress edges,
    at least as many as one episode takes) + gamma^(horizon-1) P. So
    P = -(2 bound G + K p + 1) / gamma^horizon.
    """
    g = float(horizon) if gamma == 1.0 else (1.0 - gamma**horizon) / (1.0 - gamma)
    k = max((d for d in machine.distance if d is not None), default=0)
    k = max(k, sum(1 for t in machine.transitions if t.kind == "progress"))
    return -(2.0 * bound * g + k * machine.progress_reward + 1.0) / max(gamma**horizon, 1e-300)


def violation_penalty(machine: RewardMachine, cfg: RMConfig, env: Any) -> float:
    """The sink reward of a run: ``cfg.violation_penalty``, or the automatic one."""
    if cfg.violation_penalty is not None:
        return float(cfg.violation_penalty)
    return auto_violation_penalty(
        machine, episode_horizon(machine, cfg), cfg.gamma, loop_reward_bound(cfg, env)
    )


def episode_horizon(machine: RewardMachine, cfg: RMConfig) -> int:
    d = machine.distance[machine.initial] or 0
    return cfg.horizon_per_target * d + cfg.horizon_extra


def count_step(learner: Any, cfg: RMConfig) -> None:
    """One real env step of a TD3 learner (``env_steps``, ``pending``, ``agent``): counted,
    and once past the warm-up every ``train_every``-th step trains the agent."""
    learner.env_steps += 1
    if learner.env_steps > cfg.learning_starts:
        learner.pending += 1
        if learner.pending >= cfg.train_every:
            learner.agent.train(cfg.gradient_steps)
            learner.pending = 0


def one_hot(index: np.ndarray, width: int) -> np.ndarray:
    out = np.zeros((len(index), width))
    ok = (index >= 0) & (index < width)
    out[np.flatnonzero(ok), index[ok]] = 1.0
    return out


class Learner(Protocol):
    """A method's training state, driven episode by episode by :func:`run_product`."""

    env_steps: int
    episodes: int

    def episode(self, rng: np.random.Generator) -> None:
        """One training episode from the start distribution (updates the counters)."""
        ...

    def rollout_policy(self) -> Any:
        """The current greedy policy as a RolloutPolicy."""
        ...

    def state(self) -> tuple[dict[str, Any], dict[str, Any]]:
        """(tensors, JSON-able data) to continue exactly."""
        ...

    def load_state(self, tensors: dict[str, Any], data: dict[str, Any]) -> None: ...

    def final(self) -> tuple[dict[str, Any], dict[str, Any]]:
        """(tensors, JSON-able data) of the final policy, as ``load_policy`` reads them."""
        ...


def run_product(
    ctx: TrainContext, learner: Learner, cfg: RMConfig, extra: dict[str, Any]
) -> RunManifest:
    """Train ``learner`` to its budget with curve points and checkpoints (module docstring).
    The learners' TD3 is numpy (algos/td3_agent.py): its matrix products are small (2 x 30
    layers, batches of 100 x the copies per step), so BLAS runs them on one thread here;
    spread over a machine's cores each costs more in thread hand-offs than it saves, and
    on a loaded machine many times more (docs/benchmarks.md, "The reward-machine methods'
    speed")."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        return _run(ctx, learner, cfg, extra)


def _run(ctx: TrainContext, learner: Learner, cfg: RMConfig, extra: dict[str, Any]) -> RunManifest:
    m, cb, b = ctx.manifest, ctx.callback, ctx.bound
    rng = np.random.default_rng([b.task.seed, 31])
    data = m.method_data
    if "policy" in data and "checkpoint" not in data:  # a complete run: nothing to resume
        m.status = "complete"
        cb.on_checkpoint(m)
        cb.on_finish(m)
        return m
    wall0 = 0.0
    if "checkpoint" in data:  # resume from the last checkpoint
        rec = data["checkpoint"]
        try:
            path = layout.run_path(ctx.run_dir, CHECKPOINT)
            tensors = check_tensors(path, ck.load_tensors(path, rec["sha256"]))
            learner.load_state(tensors, rec["learner"])
            rng.bit_generator.state = rec["rng"]
            wall0 = float(rec["wall_s"])
        except (KeyError, TypeError, ValueError, RuntimeError) as e:
            raise CheckpointError(
                f"{ctx.run_dir / CHECKPOINT}: the checkpoint does not fit this run ({e})"
            ) from None
    data.update(extra)
    cb.on_checkpoint(m)
    cb.on_start(ctx.run_dir, b.graph, 0)
    t0 = time.perf_counter() - wall0
    eval_rng = lambda: np.random.default_rng([b.task.seed, 32, learner.env_steps])  # noqa: E731
    next_eval = (learner.env_steps // cfg.eval_every + 1) * cfg.eval_every
    idle = 0
    while learner.env_steps < cfg.env_steps:
        before = learner.env_steps
        learner.episode(rng)
        idle = idle + 1 if learner.env_steps == before else 0
        if idle >= 100:
            raise TrainingError(
                "100 episodes in a row ended before their first step: the machine is done "
                "at the start state, so there is nothing to learn"
            )
        if learner.env_steps >= next_eval and learner.env_steps < cfg.env_steps:
            row, _ = _point(ctx, learner, cfg, eval_rng(), t0)
            tensors, ldata = learner.state()
            files = RunFiles(tensors={CHECKPOINT: tensors})
            cb.on_files(files)
            data["checkpoint"] = {
                "sha256": files.sha256[CHECKPOINT],
                "learner": ldata,
                "rng": rng.bit_generator.state,
                "wall_s": round(time.perf_counter() - t0, 3),
            }
            m.total_env_steps = learner.env_steps
            cb.on_checkpoint(m)
            cb.on_curve(row)  # after the checkpoint that covers it: a resume never repeats it
            next_eval = (learner.env_steps // cfg.eval_every + 1) * cfg.eval_every
    row, succ = _point(ctx, learner, cfg, eval_rng(), t0)
    cb.on_curve(row)
    tensors, fdata = learner.final()
    files = RunFiles(tensors={POLICY: tensors})
    cb.on_files(files)
    data["policy"] = {"weights": POLICY, "sha256": files.sha256[POLICY], **fdata}
    data["final_success"] = succ
    data.pop("checkpoint", None)
    m.total_env_steps = learner.env_steps
    m.search_wall_s = round(time.perf_counter() - t0, 3)
    m.status = "complete"
    cb.on_checkpoint(m)
    cb.on_finish(m)
    return m


def _point(
    ctx: TrainContext, learner: Learner, cfg: RMConfig, rng, t0: float
) -> tuple[dict[str, Any], float]:
    """The curve row of the current policy, and its success."""
    from dirl_cli.task.rollouts import curve_row, judged_success

    wins, horizon = judged_success(ctx.bound, learner.rollout_policy(), cfg.eval_episodes, rng)
    n = cfg.eval_episodes
    wall = round(time.perf_counter() - t0, 3)
    row = curve_row(
        learner.env_steps, wins, n, wall, train_episodes=learner.episodes, horizon=horizon
    )
    return row, wins / n


def load_final(run_dir: Path, manifest: RunManifest) -> tuple[dict[str, Any], dict[str, Any]]:
    """(tensors, data) of a complete run's final policy."""
    rec = manifest.method_data.get("policy")
    if not isinstance(rec, dict) or rec.get("weights") != POLICY:
        raise CheckpointError(f"{run_dir}/manifest.json: no final policy recorded")
    path = layout.run_path(run_dir, POLICY)
    return check_tensors(path, ck.load_tensors(path, rec.get("sha256"))), rec
