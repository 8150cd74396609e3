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

import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Protocol

import numpy as np

from dirl_cli import checkpoint as ck
from dirl_cli import layout
from dirl_cli.algos.td3 import TD3Config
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

if TYPE_CHECKING:  # annotations only: a method module never imports the binding layer
    from dirl_cli.bind import Bound

CHECKPOINT = layout.CHECKPOINT
POLICY = layout.FINAL_POLICY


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
    violation_penalty: Annotated[float, Range(-1e12, 0)] | None = None
    """Reward of every edge into the machine's sink (the step the spec is violated for
    good; the reference: 0). None: the lowest penalty with which no violating episode
    scores above a satisfying one (:func:`auto_violation_penalty`); 0: the reference's."""
    loop_reward_bound: Annotated[float, Range(0, 1e9, open_lo=True)] | None = None
    """B, the largest |loop reward| the world pays, which the automatic violation penalty
    is built on. None: rooms, the grid's L1 extent (no point is farther from a box);
    elsewhere 10."""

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
    """The task's compiled machine, with its violation penalty, and its stepper; a spec no
    trajectory satisfies is an error."""
    cfg = bound.task.method_config
    machine = compile_machine(bound.task.spec, progress_reward=getattr(cfg, "progress_reward", 1.0))
    if machine.terminal is None or machine.distance[machine.initial] is None:
        raise TrainingError("no trajectory satisfies the specification; there is nothing to learn")
    if isinstance(cfg, RMConfig):
        machine = replace(machine, sink_reward=violation_penalty(machine, cfg, bound.task.env))
    return machine, MachineStepper(machine, bound.fns)


def loop_reward_bound(cfg: RMConfig, env: Any) -> float:
    """B: ``cfg.loop_reward_bound``, else for a rooms grid its L1 extent (every atom's value,
    hence every loop reward, lies in [-B, B] on the grid), else 10."""
    if cfg.loop_reward_bound is not None:
        return float(cfg.loop_reward_bound)
    if getattr(env, "kind", "") == "rooms":
        return float(env.period) * float(env.grid[0] + env.grid[1])
    return 10.0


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
            tensors = ck.load_tensors(layout.run_path(ctx.run_dir, CHECKPOINT), rec["sha256"])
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
    from dirl_cli.rollouts import curve_row, judged_success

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
    return ck.load_tensors(layout.run_path(run_dir, POLICY), rec.get("sha256")), rec
