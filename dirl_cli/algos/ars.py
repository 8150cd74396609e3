"""Augmented Random Search, V2-t (Mania, Guy and Recht 2018), for one edge policy.

Each iteration draws ``directions`` Gaussian perturbations delta_k of every weight of an
MLP policy, rolls out theta + nu delta_k and theta - nu delta_k once each from the same
start state (so each pair is a clean finite difference), keeps the ``top`` directions
ranked by max(r+, r-) and moves along them:

    theta <- theta + alpha / (b sigma_R) * sum_k (r+_k - r-_k) nu delta_k,

with sigma_R the standard deviation of the 2b returns used. Observations are normalised
per coordinate by the running mean and standard deviation of every state visited in
training (V2); the statistics change between iterations, never inside one.

All 2 x directions rollouts of an iteration run together in one :class:`EdgeVecEnv`, and
each step is one batched forward pass of the stacked perturbed weights (P, out, in).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from dirl_cli.algos.base import LearnCallback, LearnResult
from dirl_cli.algos.nets import MLPPolicy, init_mlp
from dirl_cli.envs.edge import EdgeTask, EdgeVecEnv


@dataclass
class ARSConfig:
    """Hyperparameters of ARS V2-t (defaults: the DiRL paper's rooms experiments)."""

    directions: int = 30
    """Perturbation directions N per iteration; each is rolled out as +delta and -delta."""
    top: int = 15
    """Directions b used in the update, the best by max(r+, r-)."""
    noise: float = 0.05
    """Perturbation scale nu."""
    step_size: float = 0.3
    """alpha: the update moves along the perturbations nu delta, not the unit directions
    delta, so the textbook step is alpha * nu = 0.015 per b sigma_R (what the original
    code effectively used; the textbook 0.3 diverges on rooms edges)."""
    hidden: tuple[int, ...] = (30, 30)
    """Hidden layer sizes of the MLP policy (ReLU hidden, tanh output)."""
    episodes: int = 30000
    """Training episodes per edge (the paper's k); iterations = episodes // (2 directions)."""
    stop_success: float | None = 1.0
    """Stop early once a check of the unperturbed policy succeeds this often; None never
    checks and always runs every iteration."""
    check_trigger: float = 0.8
    """Check when this fraction of an iteration's perturbed rollouts succeeded."""
    check_every: int = 1
    """At most one check per this many iterations."""
    check_episodes: int = 100
    """Rollouts of the unperturbed policy in an early-stop check (counted in env_steps)."""
    min_std: float = 1e-6
    """Observation coordinates whose running std is below this are not rescaled."""

    def iterations(self, episodes: int | None = None) -> int:
        """ARS iterations that spend ``episodes`` (default ``self.episodes``) training rollouts."""
        return max(1, (self.episodes if episodes is None else episodes) // (2 * self.directions))


class _RunningStat:
    """Per-coordinate mean and variance of a stream of batches (Chan et al.'s merge)."""

    def __init__(self, dim: int):
        self.count = 0
        self.mean = np.zeros(dim)
        self.m2 = np.zeros(dim)

    def push(self, x: np.ndarray) -> None:
        n = len(x)
        if n == 0:
            return
        mean = x.mean(axis=0)
        m2 = ((x - mean) ** 2).sum(axis=0)
        total = self.count + n
        delta = mean - self.mean
        self.mean = self.mean + delta * (n / total)
        self.m2 = self.m2 + m2 + delta**2 * (self.count * n / total)
        self.count = total

    def mean_std(self, min_std: float) -> tuple[np.ndarray, np.ndarray]:
        if self.count < 2:
            return np.zeros_like(self.mean), np.ones_like(self.mean)
        std = np.sqrt(self.m2 / self.count)
        return self.mean.copy(), np.where(std < min_std, 1.0, std)


def _rollout_stacked(
    env: EdgeVecEnv,
    params: list[np.ndarray],
    mean: np.ndarray,
    std: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    states: np.ndarray,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One episode per perturbed policy; ``params`` = [W0, b0, W1, b1, ...] stacked (P, ...).

    Returns (returns (P,), success (P,), the visited observations (k, obs_dim)).
    """
    task = env.task
    n = env.n
    obs = env.reset(rng, states)
    visited = np.empty((task.horizon + 1, n, obs.shape[1]))
    stepped = np.zeros((task.horizon + 1, n), dtype=bool)
    visited[0] = obs
    stepped[0] = True
    returns = np.zeros(n)
    inv_std = 1.0 / std
    half = 0.5 * (high - low)
    n_layers = len(params) // 2
    done = env.done
    for t in range(task.horizon):
        active = ~done
        if not active.any():
            break
        x = ((obs - mean) * inv_std)[:, :, None]
        for i in range(n_layers):
            x = np.matmul(params[2 * i], x)
            x += params[2 * i + 1][:, :, None]
            if i < n_layers - 1:
                np.maximum(x, 0.0, out=x)
        action = low + (np.tanh(x[:, :, 0]) + 1.0) * half
        obs, reward, done, _ = env.step(action)
        returns += reward
        visited[t + 1] = obs
        stepped[t + 1] = active
    return returns, env.success.copy(), visited[stepped]


def _policy(params: list[np.ndarray], mean, std, low, high) -> MLPPolicy:
    return MLPPolicy(
        weights=[p.copy() for p in params[0::2]],
        biases=[p.copy() for p in params[1::2]],
        obs_mean=mean,
        obs_std=std,
        act_low=np.asarray(low, dtype=np.float64),
        act_high=np.asarray(high, dtype=np.float64),
        activation="relu",
    )


def evaluate_success(
    policy: MLPPolicy, task: EdgeTask, episodes: int, rng: np.random.Generator
) -> tuple[float, int]:
    """Success rate of ``policy`` over ``episodes`` fresh rollouts, and the env steps spent."""
    env = EdgeVecEnv(task, episodes)
    obs = env.reset(rng)
    for _ in range(task.horizon):
        if env.done.all():
            break
        obs, _, _, _ = env.step(policy.act(obs))
    return float(env.success.mean()), env.steps_taken


def learn(
    task: EdgeTask,
    cfg: ARSConfig,
    rng: np.random.Generator,
    callback: LearnCallback | None = None,
    episodes: int | None = None,
) -> LearnResult:
    """Train an edge policy with ARS V2-t; ``episodes`` overrides ``cfg.episodes``."""
    sim = task.sim
    low = np.asarray(sim.act_low, dtype=np.float64)
    high = np.asarray(sim.act_high, dtype=np.float64)
    init = init_mlp(sim.obs_dim, sim.act_dim, cfg.hidden, low, high, rng)
    params = [p for wb in zip(init.weights, init.biases, strict=True) for p in wb]
    n_dir, top, nu = cfg.directions, min(cfg.top, cfg.directions), cfg.noise
    iterations = cfg.iterations(episodes)
    stat = _RunningStat(sim.obs_dim)
    env = EdgeVecEnv(task, 2 * n_dir)
    check_steps = 0
    last_check = -(10**9)
    log: list[dict] = []
    for it in range(iterations):
        mean, std = stat.mean_std(cfg.min_std)
        deltas = [rng.standard_normal((n_dir, *p.shape)) for p in params]
        stacked = [np.concatenate([p + nu * d, p - nu * d]) for p, d in zip(params, deltas, strict=True)]
        idx = rng.integers(0, len(task.start_states), size=n_dir)
        states = task.start_states[np.concatenate([idx, idx])]
        returns, success, visited = _rollout_stacked(env, stacked, mean, std, low, high, states, rng)
        stat.push(visited)

        r_plus, r_minus = returns[:n_dir], returns[n_dir:]
        best = np.argsort(-np.maximum(r_plus, r_minus), kind="stable")[:top]
        sigma = float(np.concatenate([r_plus[best], r_minus[best]]).std())
        if sigma > 0.0:
            coef = (r_plus[best] - r_minus[best]) * (cfg.step_size * nu / (top * sigma))
            for p, d in zip(params, deltas, strict=True):
                p += np.tensordot(coef, d[best], axes=1)

        row = {
            "iteration": it + 1,
            "iterations": iterations,
            "env_steps": env.steps_taken + check_steps,
            "mean_return": float(returns.mean()),
            "success_rate": float(success.mean()),
            "sigma_r": sigma,
        }
        stop = False
        if (
            cfg.stop_success is not None
            and row["success_rate"] >= cfg.check_trigger
            and it + 1 - last_check >= cfg.check_every
        ):
            last_check = it + 1
            mean, std = stat.mean_std(cfg.min_std)
            rate, steps = evaluate_success(
                _policy(params, mean, std, low, high), task, cfg.check_episodes, rng
            )
            check_steps += steps
            row["env_steps"] += steps
            row["check_success"] = rate
            row["check_steps"] = steps
            stop = rate >= cfg.stop_success
        log.append(row)
        if callback is not None and callback(dict(row)) is False:
            break
        if stop:
            break
    mean, std = stat.mean_std(cfg.min_std)
    return LearnResult(
        policy=_policy(params, mean, std, low, high),
        env_steps=env.steps_taken + check_steps,
        log=log,
    )


def config_dict(cfg: ARSConfig) -> dict:
    """The resolved configuration as a JSON-able dict."""
    d = asdict(cfg)
    d["hidden"] = list(cfg.hidden)
    return d
