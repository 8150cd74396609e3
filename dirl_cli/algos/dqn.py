"""Double DQN (van Hasselt et al. 2016) for one edge of a world with Discrete actions,
exposed as ``learn(task, cfg, rng) -> LearnResult``.

A Q-network scores each action; experience comes from ``cfg.n_envs`` edge episodes run in
lockstep by :class:`~dirl_cli.envs.edge.EdgeVecEnv` (its shaped reward, done and success),
epsilon-greedy with epsilon falling linearly from ``eps_start`` to ``eps_end`` over the
first ``eps_steps`` transitions. A transition is *terminal* when the edge succeeded or
safety was lost for good; reaching the horizon is a truncation, so the target bootstraps
there. The target is r + gamma Q_target(s', argmax_a Q(s', a)), the loss Huber's, the
gradient's norm clipped to ``grad_clip`` before an Adam step, one step per
``train_every`` transitions once ``learning_starts`` are stored, and the target network
a copy of the online one every ``target_every`` steps. Observations are normalised by the
mean and standard deviation of the warm-up transitions, fixed from then on.

The result is the :class:`~dirl_cli.algos.nets.MLPPolicy` architecture (a Discrete world's
simulator takes the action of the highest of the policy's ``act_dim`` scores, each in
[-1, 1]): the Q-network with its output layer centred over the actions and scaled, so
that tanh keeps the greedy action, and export keeps working.

Early stop, as ARS's (:mod:`dirl_cli.algos.ars`): every ``check_every`` iterations (one
iteration is the ``n_envs`` lockstep episodes) once a fifth of an iteration's episodes
succeeded, the greedy policy is rolled out ``check_episodes`` times, abandoned as soon as
``stop_success`` is out of reach, and training stops when it passes. The policy returned
is the one whose check came nearest to passing (most successes; the last one at a tie),
which is the last one when the last check passed; a value learner's greedy policy swings
between good and worse as its Q-values move (measured: docs/benchmarks.md, "A value
learner for Discrete worlds"). It also stops once ``stall_checks`` checks in a row came no
nearer (``plateaued``), and gives up as ARS does when no training episode has succeeded
and its closest approach stalled (``giveup_window``, ``giveup_gain``). The edge's cost is
estimated on fresh rollouts of the returned policy, after training.
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np

from dirl_cli.algos.base import DEFAULT_EPISODES, LearnCallback, LearnResult
from dirl_cli.algos.checks import CheckedStops
from dirl_cli.algos.nets import MLPPolicy
from dirl_cli.core.limits import (
    BUFFER_WHY,
    MAX_BATCH,
    MAX_BUFFER,
    MAX_EPISODES,
    MAX_LAYERS,
    MAX_ROLLOUTS,
    MAX_WIDTH,
    ROLLOUTS_WHY,
    WIDTH_WHY,
)
from dirl_cli.envs.abilities import has_discrete_actions
from dirl_cli.envs.edge import EdgeTask, EdgeVecEnv
from dirl_cli.files.dataclass_yaml import Len, Range, WeightsFit


@dataclass
class DQNConfig:
    """Hyperparameters of :func:`learn` (defaults: chosen on Acrobot's swing-up edge and
    measured there and on MountainCar's first swing, docs/benchmarks.md, "A value learner
    for Discrete worlds")."""

    hidden: Annotated[
        tuple[Annotated[int, Range(1, MAX_WIDTH, why=WIDTH_WHY)], ...],
        Len(1, MAX_LAYERS),
        WeightsFit(4, 4, "for the online and target networks and Adam's two moments"),
    ] = (64, 64)
    """Hidden layer sizes of the Q-network (ReLU)."""
    lr: Annotated[float, Range(0, 10, open_lo=True)] = 1e-3
    """Adam learning rate."""
    gamma: Annotated[float, Range(0, 1)] = 0.99
    """Discount factor."""
    buffer_size: Annotated[int, Range(1, MAX_BUFFER, why=BUFFER_WHY)] = 100_000
    """Replay buffer capacity (transitions)."""
    batch_size: Annotated[int, Range(1, MAX_BATCH)] = 64
    """Transitions per gradient step."""
    learning_starts: Annotated[int, Range(1, MAX_BUFFER, why=BUFFER_WHY)] = 1000
    """Transitions stored before the first gradient step (they fix the normalisation)."""
    train_every: Annotated[int, Range(1, 10_000)] = 4
    """Transitions per gradient step."""
    target_every: Annotated[int, Range(1, 10_000_000)] = 250
    """Gradient steps between copies of the online network into the target network."""
    eps_start: Annotated[float, Range(0, 1)] = 1.0
    """Epsilon of the first transition."""
    eps_end: Annotated[float, Range(0, 1)] = 0.05
    """Epsilon from ``eps_steps`` transitions on."""
    eps_steps: Annotated[int, Range(1, 1_000_000_000)] = 50_000
    """Transitions over which epsilon falls linearly from ``eps_start`` to ``eps_end``."""
    grad_clip: Annotated[float, Range(0, 1e6, open_lo=True)] = 10.0
    """Largest norm of the gradient (all parameters together)."""
    n_envs: Annotated[int, Range(1, MAX_ROLLOUTS, why=ROLLOUTS_WHY)] = 8
    """Edge episodes run in lockstep: one iteration."""
    obs_std_floor: Annotated[float, Range(0, 1e6)] = 1e-6
    """Observation coordinates whose warm-up std is below this are divided by this."""
    stop_success: Annotated[float, Range(0, 1, open_lo=True)] | None = 0.995
    """Stop once a check of the greedy policy succeeds this often; None never checks."""
    check_every: Annotated[int, Range(1, MAX_EPISODES)] = 10
    """Iterations between checks."""
    check_trigger: Annotated[float, Range(0, 1)] = 0.2
    """Check only when this fraction of the iteration's episodes succeeded."""
    check_episodes: Annotated[int, Range(1, MAX_ROLLOUTS, why=ROLLOUTS_WHY)] = 500
    """Rollouts of the greedy policy in a check (counted in env_steps)."""
    stall_checks: Annotated[int, Range(1, MAX_EPISODES)] | None = 30
    """Stop once this many checks in a row came no nearer to passing than the best one;
    None never stops on a stall."""
    giveup_window: Annotated[int, Range(1, MAX_EPISODES)] | None = 40
    """As ARS's: give up, while no training episode has succeeded, once the mean closest
    approach over the last ``giveup_window`` iterations gained less than ``giveup_gain`` of
    the remaining gap on the window before. None never gives up."""
    giveup_gain: Annotated[float, Range(0, 1e6)] = 0.005
    """Least gain that counts as progress for ``giveup_window``."""
    torch_threads: Annotated[int, Range(1, 1024)] = 1
    """Torch intra-op threads (capped at os.cpu_count())."""

    def episodes_per_iteration(self) -> int:
        """Edge episodes per log row: the ``n_envs`` run in lockstep (the learner seam's
        :class:`~dirl_cli.algos.base.IterationUnit`)."""
        return int(self.n_envs)


def _net(sizes: list[int]) -> Any:
    import torch

    layers: list[Any] = []
    for i in range(len(sizes) - 1):
        layers.append(torch.nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(torch.nn.ReLU())
    return torch.nn.Sequential(*layers)


def greedy_policy(
    net: Any,
    mean: np.ndarray,
    std: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    probe: np.ndarray,
) -> MLPPolicy:
    """The :class:`MLPPolicy` whose highest score is ``net``'s greedy action: the output
    layer centred over the actions (a state's mean Q-value subtracted, still one linear
    layer) and scaled so that the centred values of the ``probe`` observations lie in
    [-1, 1], where tanh is far from rounding two scores to the same number."""
    f64 = lambda t: t.detach().double().numpy().copy()  # noqa: E731
    linears = [m for m in net if hasattr(m, "weight")]
    weights = [f64(m.weight) for m in linears]
    biases = [f64(m.bias) for m in linears]
    weights[-1] = weights[-1] - weights[-1].mean(axis=0)
    biases[-1] = biases[-1] - biases[-1].mean()
    pol = MLPPolicy(weights, biases, mean.copy(), std.copy(), low.copy(), high.copy())
    x = (np.asarray(probe, dtype=np.float64) - mean) / std
    for w, b in zip(weights[:-1], biases[:-1], strict=True):
        x = np.maximum(x @ w.T + b, 0.0)
    spread = float(np.abs(x @ weights[-1].T + biases[-1]).max(initial=0.0))
    if spread > 0.0:
        pol.weights[-1] = weights[-1] / spread
        pol.biases[-1] = biases[-1] / spread
    return pol


def learn(
    task: EdgeTask,
    cfg: DQNConfig,
    rng: np.random.Generator,
    callback: LearnCallback | None = None,
    episodes: int = DEFAULT_EPISODES,
) -> LearnResult:
    """Train an edge policy with Double DQN on a budget of ``episodes`` training episodes."""
    import torch

    if not has_discrete_actions(task.sim):
        raise ValueError(
            "train.algo: dqn learns worlds with Discrete actions only; this world's actions "
            "are continuous (use ars or td3)"
        )
    threads = torch.get_num_threads()
    torch.set_num_threads(max(1, min(cfg.torch_threads, os.cpu_count() or 1)))
    try:
        return _learn(task, cfg, rng, callback, episodes)
    finally:
        torch.set_num_threads(threads)


class _Replay:
    """The replay buffer: float32 rows in a ring, sampled uniformly by the learner's rng."""

    def __init__(self, cap: int, obs_dim: int):
        self.obs = np.zeros((cap, obs_dim), dtype=np.float32)
        self.next = np.zeros((cap, obs_dim), dtype=np.float32)
        self.act = np.zeros(cap, dtype=np.int64)
        self.rew = np.zeros(cap, dtype=np.float32)
        self.term = np.zeros(cap, dtype=np.float32)
        self.cap, self.size, self.ptr = cap, 0, 0

    def add(self, obs, act, rew, nxt, term) -> None:
        slots = (self.ptr + np.arange(len(obs))) % self.cap
        self.obs[slots], self.next[slots], self.act[slots] = obs, nxt, act
        self.rew[slots], self.term[slots] = rew, term
        self.ptr = int((self.ptr + len(obs)) % self.cap)
        self.size = min(self.cap, self.size + len(obs))

    def probe(self) -> np.ndarray:
        """Up to 4096 stored observations (where the greedy policy's scores are scaled)."""
        return self.obs[: min(self.size, 4096)]


def _learn(
    task: EdgeTask,
    cfg: DQNConfig,
    rng: np.random.Generator,
    callback: LearnCallback | None,
    episodes: int,
) -> LearnResult:
    import torch

    sim = task.sim
    obs_dim, n_act = sim.obs_dim, sim.act_dim
    low = np.asarray(sim.act_low, dtype=np.float64)
    high = np.asarray(sim.act_high, dtype=np.float64)
    seed = int(rng.integers(0, 2**62))
    with torch.random.fork_rng():  # nn.Linear initialises from the global generator
        torch.manual_seed(seed)
        q = _net([obs_dim, *cfg.hidden, n_act])
    q_target = copy.deepcopy(q)
    q_target.requires_grad_(False)
    opt = torch.optim.Adam(q.parameters(), lr=cfg.lr)
    rb = _Replay(int(cfg.buffer_size), obs_dim)
    norm = {"mean": np.zeros(obs_dim), "std": np.ones(obs_dim)}
    t_norm = [torch.zeros(obs_dim), torch.ones(obs_dim)]  # the same, as float32 tensors

    def normed(obs: np.ndarray) -> Any:
        return (torch.as_tensor(obs, dtype=torch.float32) - t_norm[0]) / t_norm[1]

    def scores(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return q(normed(obs)).numpy()

    def update() -> None:
        idx = rng.integers(0, rb.size, size=cfg.batch_size)
        s, s2 = normed(rb.obs[idx]), normed(rb.next[idx])
        with torch.no_grad():
            best = q(s2).argmax(1, keepdim=True)  # Double DQN: the online net chooses
            nxt = q_target(s2).gather(1, best).squeeze(1)
            y = (
                torch.as_tensor(rb.rew[idx])
                + cfg.gamma * (1.0 - torch.as_tensor(rb.term[idx])) * nxt
            )
        qa = q(s).gather(1, torch.as_tensor(rb.act[idx])[:, None]).squeeze(1)
        loss = torch.nn.functional.smooth_l1_loss(qa, y)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(q.parameters(), cfg.grad_clip)
        opt.step()

    def greedy() -> MLPPolicy:
        return greedy_policy(q, norm["mean"], norm["std"], low, high, rb.probe())

    n = cfg.n_envs
    iterations = max(1, episodes // n)
    env = EdgeVecEnv(task, n)
    check_env = EdgeVecEnv(task, n)
    transitions = pending = grad_steps = 0
    stops = CheckedStops(task, cfg, episodes)
    log: list[dict[str, Any]] = []
    rows = np.arange(n)
    eps = cfg.eps_start
    for it in range(1, iterations + 1):
        obs = env.reset(rng)
        returns = np.zeros(n)
        while not env.done.all():
            active = ~env.done
            eps = cfg.eps_start + (cfg.eps_end - cfg.eps_start) * min(
                1.0, transitions / cfg.eps_steps
            )
            choice = scores(obs).argmax(1)
            choice = np.where(rng.random(n) < eps, rng.integers(0, n_act, size=n), choice)
            actions = np.full((n, n_act), -1.0)
            actions[rows, choice] = 1.0
            next_obs, reward, _, success = env.step(actions)
            returns += reward
            lost = ~(env.psi | env.ok) & task.end_on_violation  # safety lost: episode over
            k = np.flatnonzero(active)  # reaching the horizon is a truncation, not terminal
            rb.add(obs[k], choice[k], reward[k], next_obs[k], (success | lost)[k])
            obs = next_obs
            first = transitions < cfg.learning_starts
            transitions += len(k)
            if transitions < cfg.learning_starts:
                continue
            if first:  # the warm-up's statistics, fixed from here on
                seen = rb.obs[: rb.size].astype(np.float64)
                norm["mean"], norm["std"] = seen.mean(0), np.maximum(seen.std(0), cfg.obs_std_floor)
                t_norm[:] = [torch.as_tensor(norm[n], dtype=torch.float32) for n in ("mean", "std")]
            pending += len(k)
            while pending >= cfg.train_every:
                pending -= cfg.train_every
                update()
                grad_steps += 1
                if grad_steps % cfg.target_every == 0:
                    q_target.load_state_dict(q.state_dict())
        row: dict[str, Any] = {
            "iteration": it,
            "iterations": iterations,
            "env_steps": 0,
            "mean_return": float(returns.mean()),
            "success_rate": float(env.success.mean()),
            "closest": float(env.progress.max()),
            "epsilon": float(eps),
            "gradient_steps": grad_steps,
        }
        ready = transitions >= cfg.learning_starts
        stop = stops.after_iteration(row, env, it, ready, greedy, rng, lambda: check_env)
        row["env_steps"] = env.steps_taken + check_env.steps_taken
        log.append(row)
        if (callback is not None and callback(dict(row)) is False) or stop:
            break
    policy = stops.result(greedy)
    steps = env.steps_taken + check_env.steps_taken
    return LearnResult(policy=policy, env_steps=steps, log=log)
