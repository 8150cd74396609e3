"""TD3 (Fujimoto et al. 2018) for one edge, read top to bottom (after CleanRL's
``td3_continuous_action.py``), exposed as ``learn(task, cfg, rng) -> LearnResult``.

Twin critics with the minimum as target, target policy smoothing, delayed actor updates
and soft target updates. Experience comes from ``cfg.n_envs`` edge episodes run in
lockstep by :class:`~dirl_cli.envs.edge.EdgeVecEnv` (its shaped reward, done and
success). A transition is *terminal* when the edge succeeded or safety was lost for good
(the episode cannot succeed any more); reaching the horizon is a truncation, so the
critic bootstraps there. Defaults are the paper's (appendix "Case Study: Fetch").

The actor is the architecture of :class:`~dirl_cli.algos.nets.MLPPolicy` (observation
normalisation, ReLU hidden layers, tanh scaled to the action bounds), so the result is
that numpy policy, copied from the trained actor. The normalisation statistics are
fixed once, from the warm-up experience, and shared by the critics.

One episode at a time is the default (``n_envs=1``): on the first Fetch
edge, collection with 4 or 8 copies was only ~1-2 % faster overall (torch updates take
~85 % of the time) and, at 300 episodes, learned no better (success 0.92 vs 0.76 averaged
over 4 seeds; see benchmarks/fetch_td3.py).

Torch runs with ``cfg.torch_threads`` intra-op threads (a process-wide setting, restored
on return). On the 2-core development machine one thread is fastest: with two, the
first Fetch edge trained at 22 instead of 74 gradient steps/s (OpenMP threads spinning
against each other on small 256 x 256 products), and never faster in any measurement.
"""

from __future__ import annotations

import copy
import os
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dirl_cli.algos.base import LearnCallback, LearnResult
from dirl_cli.algos.nets import MLPPolicy, init_mlp, to_torch_module
from dirl_cli.checks import at_least, non_negative, positive, unit, widths
from dirl_cli.envs.edge import EdgeTask, EdgeVecEnv


@dataclass
class TD3Config:
    """Hyperparameters of :func:`learn` (defaults: the paper's Fetch settings)."""

    gamma: float = field(default=0.95, metadata=unit())
    """Discount factor."""
    actor_lr: float = field(default=1e-4, metadata=positive())
    """Adam learning rate of the actor."""
    critic_lr: float = field(default=1e-3, metadata=positive())
    """Adam learning rate of the twin critics."""
    tau: float = field(default=0.005, metadata=unit(open_low=True))
    """Soft target update rate: target <- (1 - tau) target + tau online."""
    buffer_size: int = field(default=200_000, metadata=at_least(1))
    """Replay buffer capacity (transitions); the oldest are overwritten."""
    train_every: int = field(default=100, metadata=at_least(1))
    """Environment steps between training phases."""
    gradient_steps: int = field(default=100, metadata=at_least(0))
    """Critic updates per training phase."""
    batch_size: int = field(default=256, metadata=at_least(1))
    """Transitions per gradient step."""
    exploration_noise: float = field(default=0.15, metadata=non_negative())
    """Std of the Gaussian action noise, in units of half the action range."""
    hidden: tuple[int, ...] = field(default=(256, 256), metadata=widths())
    """Hidden layer widths of the actor and of each critic."""
    learning_starts: int = field(default=1000, metadata=at_least(0))
    """Warm-up: environment steps with uniform random actions before any training."""
    policy_noise: float = field(default=0.2, metadata=non_negative())
    """Std of the target policy smoothing noise, in units of half the action range."""
    noise_clip: float = field(default=0.5, metadata=non_negative())
    """Clip of the target policy smoothing noise, in units of half the action range."""
    policy_delay: int = field(default=2, metadata=at_least(1))
    """Actor and target updates once every this many critic updates."""
    n_envs: int = field(default=1, metadata=at_least(1))
    """Edge episodes collected in lockstep; training still happens every ``train_every`` steps."""
    normalize_obs: bool = True
    """Normalise observations with mean/std fixed from the warm-up experience."""
    obs_std_floor: float = 1e-2
    """Lower bound of each normalisation std (coordinates nearly constant in the warm-up)."""
    torch_threads: int = field(default=1, metadata=at_least(1))
    """Torch intra-op threads (capped at os.cpu_count()); 1 was fastest on 2 cores."""


# ---------------------------------------------------------------------------------------
# Networks and replay buffer


def _fused_adam() -> dict[str, bool]:
    """``fused=True`` (faster CPU Adam) where torch has it (2.4 and later)."""
    import torch

    major, minor = (int(x) for x in torch.__version__.split(".")[:2])
    return {"fused": True} if (major, minor) >= (2, 4) else {}


def _critic(in_dim: int, hidden: tuple[int, ...]) -> Any:
    import torch

    layers: list[Any] = []
    for width in hidden:
        layers += [torch.nn.Linear(in_dim, width), torch.nn.ReLU()]
        in_dim = width
    layers.append(torch.nn.Linear(in_dim, 1))
    return torch.nn.Sequential(*layers)


class ReplayBuffer:
    """A ring buffer of (obs, action, reward, next_obs, terminal) as float32 tensors."""

    def __init__(self, capacity: int, obs_dim: int, act_dim: int):
        import torch

        self.capacity, self.ptr, self.size = capacity, 0, 0
        self.obs = torch.zeros((capacity, obs_dim))
        self.act = torch.zeros((capacity, act_dim))
        self.rew = torch.zeros(capacity)
        self.next_obs = torch.zeros((capacity, obs_dim))
        self.term = torch.zeros(capacity)

    def add(self, obs, act, rew, next_obs, term) -> None:
        import torch

        for i0 in range(0, len(obs), self.capacity):  # batches larger than the buffer
            rows = slice(i0, i0 + self.capacity)
            k = len(obs[rows])
            idx = (self.ptr + np.arange(k)) % self.capacity
            for buf, x in (
                (self.obs, obs), (self.act, act), (self.rew, rew),
                (self.next_obs, next_obs), (self.term, term),
            ):  # fmt: skip
                buf[idx] = torch.as_tensor(np.asarray(x[rows], dtype=np.float32))
            self.ptr = (self.ptr + k) % self.capacity
            self.size = min(self.size + k, self.capacity)

    def sample(self, batch_size: int, gen: Any) -> tuple[Any, ...]:
        import torch

        idx = torch.randint(0, self.size, (batch_size,), generator=gen)
        return self.obs[idx], self.act[idx], self.rew[idx], self.next_obs[idx], self.term[idx]


def fit_normalizer(rb: ReplayBuffer, std_floor: float, *actors: Any) -> None:
    """Fix the actors' observation mean/std to those of the buffer's observations."""
    seen = rb.obs[: rb.size]
    for m in actors:
        m.obs_mean.copy_(seen.mean(0))
        m.obs_std.copy_(seen.std(0, correction=0).clamp_min(std_floor))


def actor_to_policy(actor: Any, act_low: np.ndarray, act_high: np.ndarray) -> MLPPolicy:
    """The numpy :class:`MLPPolicy` computing the same function as a torch actor."""
    f64 = lambda t: t.detach().cpu().double().numpy().copy()  # noqa: E731
    return MLPPolicy(
        weights=[f64(layer.weight) for layer in actor.layers],
        biases=[f64(layer.bias) for layer in actor.layers],
        obs_mean=f64(actor.obs_mean),
        obs_std=f64(actor.obs_std),
        act_low=np.asarray(act_low, dtype=np.float64).copy(),
        act_high=np.asarray(act_high, dtype=np.float64).copy(),
        activation="relu",
    )


# ---------------------------------------------------------------------------------------
# The algorithm


def learn(
    task: EdgeTask,
    cfg: TD3Config,
    rng: np.random.Generator,
    callback: LearnCallback | None = None,
    episodes: int = 1000,
) -> LearnResult:
    """Train an edge policy with TD3 for ``episodes`` edge episodes (warm-up included)."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(max(1, min(cfg.torch_threads, os.cpu_count() or 1)))
    try:
        return _learn(task, cfg, rng, callback, episodes)
    finally:
        torch.set_num_threads(threads)


def _learn(
    task: EdgeTask,
    cfg: TD3Config,
    rng: np.random.Generator,
    callback: LearnCallback | None,
    episodes: int,
) -> LearnResult:
    import torch
    import torch.nn.functional as F

    t_start = time.perf_counter()
    sim = task.sim
    obs_dim, act_dim = sim.obs_dim, sim.act_dim
    low = np.asarray(sim.act_low, dtype=np.float64)
    high = np.asarray(sim.act_high, dtype=np.float64)
    center, scale = (high + low) / 2.0, (high - low) / 2.0
    seed = int(rng.integers(0, 2**62))
    gen = torch.Generator().manual_seed(seed)  # replay sampling and smoothing noise

    # Actor: the MLPPolicy architecture in torch; twin critics Q(norm(obs), action in [-1, 1]).
    actor = to_torch_module(init_mlp(obs_dim, act_dim, cfg.hidden, low, high, rng))
    with torch.random.fork_rng():  # nn.Linear initialises from the global generator
        torch.manual_seed(seed)
        qf1 = _critic(obs_dim + act_dim, cfg.hidden)
        qf2 = _critic(obs_dim + act_dim, cfg.hidden)
    actor_target, qf1_target, qf2_target = (copy.deepcopy(m) for m in (actor, qf1, qf2))
    for m in (actor_target, qf1_target, qf2_target):
        m.requires_grad_(False)
    q_params = [*qf1.parameters(), *qf2.parameters()]
    fused = _fused_adam()
    q_optimizer = torch.optim.Adam(q_params, lr=cfg.critic_lr, **fused)
    actor_optimizer = torch.optim.Adam(actor.parameters(), lr=cfg.actor_lr, **fused)
    online = [*actor.parameters(), *q_params]
    targets = [*actor_target.parameters(), *qf1_target.parameters(), *qf2_target.parameters()]
    t_center = torch.as_tensor(center, dtype=torch.float32)
    t_scale = torch.as_tensor(scale, dtype=torch.float32)
    t_low, t_high = actor.act_low, actor.act_high

    def q_input(obs: Any, act: Any) -> Any:
        return torch.cat([(obs - actor.obs_mean) / actor.obs_std, (act - t_center) / t_scale], 1)

    def update(step: int) -> None:
        obs, act, rew, next_obs, term = rb.sample(cfg.batch_size, gen)
        with torch.no_grad():
            noise = torch.randn(act.shape, generator=gen) * cfg.policy_noise
            noise = noise.clamp(-cfg.noise_clip, cfg.noise_clip) * t_scale
            next_act = torch.maximum(torch.minimum(actor_target(next_obs) + noise, t_high), t_low)
            x_next = q_input(next_obs, next_act)
            q_next = torch.min(qf1_target(x_next), qf2_target(x_next)).squeeze(1)
            y = rew + (1.0 - term) * cfg.gamma * q_next
        x = q_input(obs, act)
        q_loss = F.mse_loss(qf1(x).squeeze(1), y) + F.mse_loss(qf2(x).squeeze(1), y)
        q_optimizer.zero_grad()
        q_loss.backward()
        q_optimizer.step()

        if step % cfg.policy_delay == 0:
            qf1.requires_grad_(False)  # the actor loss needs no critic gradients
            actor_loss = -qf1(q_input(obs, actor(obs))).mean()
            actor_optimizer.zero_grad()
            actor_loss.backward()
            actor_optimizer.step()
            qf1.requires_grad_(True)
            with torch.no_grad():  # target <- target + tau (online - target)
                for target, param in zip(targets, online, strict=True):
                    target.lerp_(param, cfg.tau)

    rb = ReplayBuffer(cfg.buffer_size, obs_dim, act_dim)
    envs: dict[int, EdgeVecEnv] = {}
    # transitions: steps of edge episodes (they schedule warm-up and training); the env
    # steps reported are every step simulated, replayed path prefixes included
    transitions = grad_steps = pending = episodes_done = 0
    trained = False
    recent: list[bool] = []
    log: list[dict[str, Any]] = []
    t_sim = t_train = 0.0

    while episodes_done < episodes:
        n = min(cfg.n_envs, episodes - episodes_done)
        env = envs.setdefault(n, EdgeVecEnv(task, n))
        t0 = time.perf_counter()
        obs = env.reset(rng)
        t_sim += time.perf_counter() - t0
        while not env.done.all():
            active = ~env.done
            if transitions < cfg.learning_starts:
                actions = rng.uniform(low, high, size=(n, act_dim))
            else:
                with torch.no_grad():
                    actions = actor(torch.as_tensor(obs, dtype=torch.float32)).double().numpy()
                actions += rng.normal(0.0, cfg.exploration_noise, size=actions.shape) * scale
                actions = np.clip(actions, low, high)

            t0 = time.perf_counter()
            next_obs, reward, _, success = env.step(actions)
            t_sim += time.perf_counter() - t0
            lost = ~(env.psi | env.ok) & task.end_on_violation  # safety lost: episode over
            terminal = success | lost  # reaching the horizon is a truncation, not terminal
            rb.add(obs[active], actions[active], reward[active], next_obs[active], terminal[active])
            obs = next_obs

            k = int(active.sum())
            pending += max(0, transitions + k - max(transitions, cfg.learning_starts))
            transitions += k
            if transitions >= cfg.learning_starts and pending >= cfg.train_every:
                if not trained and cfg.normalize_obs:
                    fit_normalizer(rb, cfg.obs_std_floor, actor, actor_target)
                trained = True
                t0 = time.perf_counter()
                while pending >= cfg.train_every:
                    for _ in range(cfg.gradient_steps):
                        grad_steps += 1
                        update(grad_steps)
                    pending -= cfg.train_every
                t_train += time.perf_counter() - t0

        episodes_done += n
        recent = (recent + env.success.tolist())[-100:]
        row = {
            "iteration": episodes_done,
            "iterations": episodes,
            "env_steps": sum(e.steps_taken for e in envs.values()),
            "transitions": transitions,
            "gradient_steps": grad_steps,
            "success_rate": float(np.mean(recent)),
            "batch_success": float(env.success.mean()),
            "sim_s": round(t_sim, 3),
            "train_s": round(t_train, 3),
            "wall_s": round(time.perf_counter() - t_start, 3),
        }
        log.append(row)
        if callback is not None and callback(dict(row)) is False:
            break

    env_steps = sum(e.steps_taken for e in envs.values())
    return LearnResult(policy=actor_to_policy(actor, low, high), env_steps=env_steps, log=log)
