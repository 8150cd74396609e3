"""What the reward-machine methods (QRM, CRM, HRM) share: the machine of the task, the
episode horizon, curve points judged by the spec's monitor, and a resumable training loop.

The machine is compiled from the spec (:mod:`dirl_cli.rm`) and stepped on the simulator's
observations. Training episodes start from the env's start distribution and last at most
H = m * d + c steps (BASELINES.md section 0: d = letters from the initial machine state to
the terminal one, m = 20, c = 30), ending early when the machine is terminal or in the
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

import contextlib
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Annotated, Any, Protocol

import numpy as np

from dirl_cli import checkpoint as ck
from dirl_cli.algos.td3 import TD3Config
from dirl_cli.bind import Bound
from dirl_cli.callbacks import RunFiles
from dirl_cli.dataclass_yaml import Len, Range
from dirl_cli.errors import CheckpointError, TrainingError
from dirl_cli.limits import (
    BUFFER_WHY,
    EPISODES_WHY,
    MAX_BATCH,
    MAX_BUFFER,
    MAX_EPISODES,
    MAX_LAYERS,
    MAX_ROLLOUTS,
    MAX_STEPS,
    MAX_WIDTH,
    ROLLOUTS_WHY,
    STEPS_WHY,
    WIDTH_WHY,
)
from dirl_cli.methods.base import TrainContext
from dirl_cli.record import RunManifest
from dirl_cli.rm import RewardMachine, compile_machine
from dirl_cli.rm.step import MachineStepper
from dirl_cli.tensorcheck import check_tensors

CHECKPOINT = "checkpoint/learner.safetensors"
POLICY = "policy/final.safetensors"


@dataclass
class RMConfig:
    """Settings of QRM and CRM (defaults: the reference's rooms DDPG settings, BASELINES.md
    section 3, except the budget, which is 10x below its 2e6-step floor for 9-rooms)."""

    env_steps: Annotated[int, Range(1, MAX_EPISODES, why=EPISODES_WHY)] = 200_000
    """Training budget: real environment steps (the reference's `num_timesteps`)."""
    horizon_per_target: Annotated[int, Range(1, MAX_STEPS, why=STEPS_WHY)] = 20
    """m in the episode horizon H = m * d + c (d: letters from the initial machine state to done)."""
    horizon_extra: Annotated[int, Range(0, MAX_STEPS, why=STEPS_WHY)] = 30
    """c in H = m * d + c."""
    eval_every: Annotated[int, Range(1, MAX_EPISODES)] = 10_000
    """Env steps between learning-curve points (and checkpoints)."""
    eval_episodes: Annotated[int, Range(1, MAX_ROLLOUTS, why=ROLLOUTS_WHY)] = 50
    """Fresh rollouts per curve point, judged by the spec's monitor (not counted)."""
    gamma: Annotated[float, Range(0, 1)] = 0.99
    """Discount factor."""
    actor_lr: Annotated[float, Range(0, 1e9, open_lo=True)] = 1e-4
    """Adam learning rate of the actor."""
    critic_lr: Annotated[float, Range(0, 1e9, open_lo=True)] = 1e-3
    """Adam learning rate of the twin critics."""
    tau: Annotated[float, Range(0, 1, open_lo=True)] = 0.01
    """Soft target update rate."""
    hidden: Annotated[
        tuple[Annotated[int, Range(1, MAX_WIDTH, why=WIDTH_WHY)], ...], Len(1, MAX_LAYERS)
    ] = (30, 30)
    """Hidden layers of the actor and of each critic."""
    batch_size: Annotated[int, Range(1, MAX_BATCH)] = 100
    """Transitions per gradient step (times the number of copies per step: CRM's machine
    states, HRM's options)."""
    buffer_size: Annotated[int, Range(1, MAX_BUFFER, why=BUFFER_WHY)] = 1_000_000
    """Replay capacity in real steps (times the copies per step)."""
    train_every: Annotated[int, Range(1, MAX_EPISODES)] = 120
    """Env steps between training phases (the reference's `nb_rollout_steps`)."""
    gradient_steps: Annotated[int, Range(0, MAX_EPISODES)] = 50
    """Gradient steps per training phase."""
    learning_starts: Annotated[int, Range(0, MAX_EPISODES)] = 1000
    """Warm-up: env steps with uniform random actions before any training."""
    progress_reward: Annotated[float, Range(0, 1e9, open_lo=True)] = 1.0
    """Reward of a machine progress edge (the reference: 1 in rooms, 50 on Fetch)."""
    exploration_noise: Annotated[float, Range(0, 1e9)] = 0.2
    """Std of the Gaussian action noise, in units of half the action range (the
    reference's parameter noise 0.2)."""

    def budgeted(self, env_steps: int) -> RMConfig:
        """These settings under a budget of ``env_steps`` (``dirl compare --budget``), with a
        curve point every 1/15 of it, so that every budget gives a curve of ~15 points."""
        return replace(self, env_steps=env_steps, eval_every=max(1, -(-env_steps // 15)))

    def td3(self, copies: int) -> TD3Config:
        """The TD3 settings, batch and buffer scaled by ``copies`` experiences per step."""
        return TD3Config(
            gamma=self.gamma,
            actor_lr=self.actor_lr,
            critic_lr=self.critic_lr,
            tau=self.tau,
            buffer_size=self.buffer_size * copies,
            batch_size=self.batch_size * copies,
            hidden=tuple(self.hidden),
            exploration_noise=self.exploration_noise,
        )


def task_machine(bound: Bound) -> tuple[RewardMachine, MachineStepper]:
    """The task's compiled machine and its stepper; a spec no trajectory satisfies is an error."""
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
    return machine, MachineStepper(machine, bound.fns)


def check_replay_size(
    bound: Bound, cfg: RMConfig, method: str, copies: int, copies_are: str, inputs: int
) -> None:
    """Refuse settings whose replay buffer or training batch, scaled by ``copies``
    experiences per real step (CRM: the live machine states; HRM: the options), would need
    more than :data:`~dirl_cli.limits.ARRAY_BUDGET` in one array, before anything is
    allocated; ``inputs``: the coordinates the learner's input adds to the observation
    (the machine state's one-hot, or the option's)."""
    from dirl_cli.limits import ARRAY_BUDGET, gib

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


@contextlib.contextmanager
def one_torch_thread():
    """Torch on one intra-op thread while training (restored after). Measured once on the
    shared 2-core machine, 3000 QRM steps: 124 s wall with the default threads, 13.5 s
    with one (the same thread contention algos/td3.py reports)."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def run_product(
    ctx: TrainContext, learner: Learner, cfg: RMConfig, extra: dict[str, Any]
) -> RunManifest:
    """Train ``learner`` to its budget with curve points and checkpoints (module docstring).
    The learners' TD3 is numpy (methods/td3_agent.py), so no torch thread setting here."""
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
            path = ctx.run_dir / CHECKPOINT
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
            _point(ctx, learner, cfg, eval_rng(), t0)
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
            next_eval = (learner.env_steps // cfg.eval_every + 1) * cfg.eval_every
    succ = _point(ctx, learner, cfg, eval_rng(), t0)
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


def _point(ctx: TrainContext, learner: Learner, cfg: RMConfig, rng, t0: float) -> float:
    from dirl_cli.rollouts import curve_row, judged_success

    wins, horizon = judged_success(ctx.bound, learner.rollout_policy(), cfg.eval_episodes, rng)
    n = cfg.eval_episodes
    wall = round(time.perf_counter() - t0, 3)
    ctx.callback.on_curve(
        curve_row(
            learner.env_steps, wins, n, wall, train_episodes=learner.episodes, horizon=horizon
        )
    )
    return wins / n


def load_final(run_dir: Path, manifest: RunManifest) -> tuple[dict[str, Any], dict[str, Any]]:
    """(tensors, data) of a complete run's final policy."""
    rec = manifest.method_data.get("policy")
    if not isinstance(rec, dict) or rec.get("weights") != POLICY:
        raise CheckpointError(f"{run_dir}/manifest.json: no final policy recorded")
    return check_tensors(
        run_dir / POLICY, ck.load_tensors(run_dir / POLICY, rec.get("sha256"))
    ), rec
