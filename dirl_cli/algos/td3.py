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

Experience comes one episode at a time by default (``n_envs=1``). Torch runs with
``cfg.torch_threads`` intra-op threads (a process-wide setting, restored on return). The
twin critics are one batched network (:class:`TwinCritic`), the replay buffer is one
tensor sampled with one gather, and the soft target update is one ``_foreach_lerp_``.
``bf16`` (off by default) runs the updates' products in bfloat16. Measured:
docs/benchmarks.md, "Fetch (TD3)".
"""

from __future__ import annotations

import copy
import functools
import os
import time
from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np

from dirl_cli.algos.base import LearnCallback, LearnResult
from dirl_cli.algos.nets import MLPPolicy, init_mlp, to_torch_module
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
from dirl_cli.envs.edge import EdgeTask, EdgeVecEnv
from dirl_cli.files.dataclass_yaml import Len, Range, WeightsFit


@dataclass
class TD3Update:
    """TD3's own settings, whoever runs its episodes (:func:`learn` on an edge, the numpy
    agent of the reward-machine methods); defaults: the paper's Fetch settings."""

    gamma: Annotated[float, Range(0, 1)] = 0.95
    """Discount factor."""
    actor_lr: Annotated[float, Range(0, 10, open_lo=True)] = 1e-4
    """Adam learning rate of the actor."""
    critic_lr: Annotated[float, Range(0, 10, open_lo=True)] = 1e-3
    """Adam learning rate of the twin critics."""
    tau: Annotated[float, Range(0, 1, open_lo=True)] = 0.005
    """Soft target update rate: target <- (1 - tau) target + tau online."""
    buffer_size: Annotated[int, Range(1, MAX_BUFFER, why=BUFFER_WHY)] = 200_000
    """Replay buffer capacity (transitions); the oldest are overwritten."""
    train_every: Annotated[int, Range(1, MAX_EPISODES)] = 100
    """Environment steps between training phases."""
    gradient_steps: Annotated[int, Range(0, MAX_EPISODES)] = 100
    """Critic updates per training phase."""
    batch_size: Annotated[int, Range(1, MAX_BATCH)] = 256
    """Transitions per gradient step."""
    exploration_noise: Annotated[float, Range(0, 100)] = 0.15
    """Std of the Gaussian action noise, in units of half the action range."""
    # actor, two critics and their targets, float32, each with a gradient and two Adam
    # moments for the trained ones: at most 6 x 4 copies of each weight
    hidden: Annotated[
        tuple[Annotated[int, Range(1, MAX_WIDTH, why=WIDTH_WHY)], ...],
        Len(1, MAX_LAYERS),
        WeightsFit(6 * 4, 4, "for the networks and their optimiser state"),
    ] = (256, 256)
    """Hidden layer widths of the actor and of each critic."""
    learning_starts: Annotated[int, Range(0, MAX_EPISODES)] = 1000
    """Warm-up: environment steps with uniform random actions before any training."""
    policy_noise: Annotated[float, Range(0, 100)] = 0.2
    """Std of the target policy smoothing noise, in units of half the action range."""
    noise_clip: Annotated[float, Range(0, 100)] = 0.5
    """Clip of the target policy smoothing noise, in units of half the action range."""
    policy_delay: Annotated[int, Range(1, MAX_EPISODES)] = 2
    """Actor and target updates once every this many critic updates."""
    normalize_obs: bool = True
    """Normalise observations with mean/std fixed from the warm-up experience."""
    obs_std_floor: Annotated[float, Range(0, 1e6, open_lo=True)] = 1e-2
    """Lower bound of each normalisation std (coordinates nearly constant in the warm-up)."""


@dataclass
class TD3Config(TD3Update):
    """Hyperparameters of :func:`learn` (defaults: the paper's Fetch settings): TD3's own
    and how this torch learner runs its edge episodes."""

    n_envs: Annotated[int, Range(1, MAX_ROLLOUTS, why=ROLLOUTS_WHY)] = 1
    """Edge episodes collected in lockstep; training still happens every ``train_every`` steps."""
    torch_threads: Annotated[int, Range(1, 1024)] = 1
    """Torch intra-op threads (capped at os.cpu_count()); 1 was fastest on 2 cores."""
    bf16: bool = False
    """Run the updates' matrix products in bfloat16 (CPU autocast; weights, Adam and losses
    stay float32). Pays only on CPUs with bfloat16 units (AMX, AVX512-BF16)."""

    def episodes_per_iteration(self) -> int:
        """Edge episodes per log row: the ``n_envs`` run in lockstep (the learner seam's
        :class:`~dirl_cli.algos.base.IterationUnit`)."""
        return int(self.n_envs)


# ---------------------------------------------------------------------------------------
# Networks and replay buffer


ONEDNN_PRODUCTS = False
"""Run the networks' float32 matrix products through oneDNN instead of torch's default
CPU BLAS (MKL). On the AMD development machine MKL's sgemm reaches ~118 GFLOP/s and
oneDNN's ~260 (1024 x 1024; MKL about half at every size timed), so a gradient step takes
~0.6x the time (docs/benchmarks.md, "Fetch (TD3)"); the sums are blocked differently, so
seeded runs are not bit-identical to MKL's. Off until Fetch success at k = 1000 is
measured with it (a learner setting would change every TD3 edge key, so this is a module
switch). Where oneDNN's linear is missing from the torch build, MKL runs whatever this says."""


@functools.cache
def _onednn_linear() -> Any:
    """``(linear, twin)`` through oneDNN with their own backward, or None where this torch
    has no oneDNN linear. ``linear(x, w, b, relu)`` = ``act(x @ w.T + b)`` (``w``: (out, in));
    ``twin(h0, h1, w, b, relu)`` = the two critics' layer (``w``: (2, in, out), ``b``: (2, 1,
    out)) on their inputs, as two outputs, so the weight gradient is one (2, in, out) tensor."""
    import torch

    try:
        lp = torch.ops.mkldnn._linear_pointwise
        lp(torch.ones(2, 3), torch.ones(4, 3), None, "none", [], "")
    except (AttributeError, NotImplementedError, RuntimeError):
        return None
    relu_grad = torch.ops.aten.threshold_backward

    def mm(x: Any, w: Any) -> Any:  # x @ w.T
        return lp(x, w, None, "none", [], "")

    def fwd(x: Any, w: Any, b: Any, relu: bool) -> Any:
        return lp(x, w, b, "relu" if relu else "none", [], "")

    class Linear(torch.autograd.Function):
        @staticmethod
        def forward(ctx, x, w, b, relu):
            y = fwd(x, w, b, relu)
            ctx.save_for_backward(x, w, y if relu else None)
            return y

        @staticmethod
        def backward(ctx, g):
            x, w, y = ctx.saved_tensors
            if y is not None:
                g = relu_grad(g, y, 0.0)
            need_x, need_w, need_b, _ = ctx.needs_input_grad
            return (
                mm(g, w.t()) if need_x else None,
                mm(g.t(), x.t()) if need_w else None,
                g.sum(0) if need_b else None,
                None,
            )

    class Twin(torch.autograd.Function):
        @staticmethod
        def forward(ctx, h0, h1, w, b, relu):
            y = [fwd(h, w[c].t(), b[c, 0], relu) for c, h in enumerate((h0, h1))]
            ctx.save_for_backward(h0, h1, w, *(y if relu else ()))
            return y[0], y[1]

        @staticmethod
        def backward(ctx, g0, g1):
            h0, h1, w, *y = ctx.saved_tensors
            g = [g0, g1]
            if y:
                g = [relu_grad(gc, yc, 0.0) for gc, yc in zip(g, y, strict=True)]
            need_h0, need_h1, need_w, need_b, _ = ctx.needs_input_grad
            return (
                mm(g[0], w[0]) if need_h0 else None,
                mm(g[1], w[1]) if need_h1 else None,
                torch.stack([mm(h0.t(), g[0].t()), mm(h1.t(), g[1].t())]) if need_w else None,
                torch.stack([gc.sum(0, keepdim=True) for gc in g]) if need_b else None,
                None,
            )

    return Linear.apply, Twin.apply


def _products() -> Any:
    """:func:`_onednn_linear`'s pair when :data:`ONEDNN_PRODUCTS` asks for it and it exists,
    else None (torch's BLAS)."""
    return _onednn_linear() if ONEDNN_PRODUCTS else None


def _fused_adam() -> dict[str, bool]:
    """``fused=True`` (faster CPU Adam) where torch has it (2.4 and later)."""
    import torch

    major, minor = (int(x) for x in torch.__version__.split(".")[:2])
    return {"fused": True} if (major, minor) >= (2, 4) else {}


class TwinCritic:
    """Q1 and Q2 as one network: layer i of both is a (2, in, out) weight and a (2, 1, out)
    bias, so each layer of the pair is one batched matrix product (``baddbmm``) and one
    tensor per layer goes through Adam and the soft target update.

    Initialised exactly as two ``torch.nn.Sequential`` critics built one after the other
    from the global torch generator (the layout the learner used before the pair was fused).
    """

    def __init__(self, in_dim: int, hidden: tuple[int, ...], linear: Any = None):
        import torch

        self.linear = linear  # None: batched products of torch's BLAS; else _onednn_linear()

        pair = []
        for _ in range(2):
            layers, d = [], in_dim
            for width in (*hidden, 1):
                layers.append(torch.nn.Linear(d, width))
                d = width
            pair.append(layers)
        self.weights = [
            torch.stack([a.weight.detach().T, b.weight.detach().T]).contiguous()
            for a, b in zip(*pair, strict=True)
        ]
        self.biases = [
            torch.stack([a.bias.detach(), b.bias.detach()])[:, None, :].contiguous()
            for a, b in zip(*pair, strict=True)
        ]
        for t in self.parameters():
            t.requires_grad_(True)

    def parameters(self) -> list[Any]:
        return [t for wb in zip(self.weights, self.biases, strict=True) for t in wb]

    def copy(self) -> TwinCritic:
        """A frozen copy (for the target network)."""
        twin = copy.copy(self)
        twin.weights = [w.detach().clone() for w in self.weights]
        twin.biases = [b.detach().clone() for b in self.biases]
        return twin

    def __call__(self, x: Any) -> Any:
        """Q1 and Q2 of the rows of ``x`` (batch, in): shape (2, batch)."""
        import torch

        last = len(self.weights) - 1
        if self.linear is not None:  # one oneDNN product per critic and layer
            h = (x, x)
            for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
                h = self.linear[1](*h, w, b, i < last)
            return torch.cat(h, 1).T
        h = x.expand(2, *x.shape)
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = torch.baddbmm(b, h, w)
            if i < last:
                h = h.relu()
        return h.squeeze(2)

    def q1(self, x: Any) -> Any:
        """Q1 of the rows of ``x``, shape (batch,), with no gradient to the critic's weights."""
        import torch

        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            if self.linear is not None:
                x = self.linear[0](x, w[0].detach().t(), b[0, 0].detach(), i < last)
                continue
            x = torch.addmm(b[0].detach(), x, w[0].detach())
            if i < last:
                x = x.relu()
        return x.squeeze(1)


class ReplayBuffer:
    """A ring buffer of (obs, action, reward, next_obs, terminal) rows in one float32 tensor,
    so a sample is one gather."""

    def __init__(self, capacity: int, obs_dim: int, act_dim: int):
        import torch

        self.capacity, self.ptr, self.size = capacity, 0, 0
        self.sizes = (obs_dim, act_dim, 1, obs_dim, 1)
        self.data = torch.zeros((capacity, sum(self.sizes)))
        self.obs, self.act, self.rew, self.next_obs, self.term = (
            v.squeeze(1) if v.shape[1] == 1 else v for v in self.data.split(self.sizes, 1)
        )  # column views

    def add(self, obs, act, rew, next_obs, term) -> None:
        import torch

        rows = np.concatenate(
            [np.asarray(x, dtype=np.float32).reshape(len(obs), -1)
             for x in (obs, act, rew, next_obs, term)], axis=1,
        )  # fmt: skip
        for i0 in range(0, len(rows), self.capacity):  # batches larger than the buffer
            chunk = rows[i0 : i0 + self.capacity]
            k = len(chunk)
            idx = (self.ptr + np.arange(k)) % self.capacity
            self.data[idx] = torch.from_numpy(chunk)
            self.ptr = (self.ptr + k) % self.capacity
            self.size = min(self.size + k, self.capacity)

    def sample(self, batch_size: int, gen: Any) -> tuple[Any, ...]:
        import torch

        idx = torch.randint(0, self.size, (batch_size,), generator=gen)
        obs, act, rew, next_obs, term = self.data.index_select(0, idx).split(self.sizes, 1)
        return obs, act, rew.squeeze(1), next_obs, term.squeeze(1)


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

    t_start = time.perf_counter()
    sim = task.sim
    obs_dim, act_dim = sim.obs_dim, sim.act_dim
    low = np.asarray(sim.act_low, dtype=np.float64)
    high = np.asarray(sim.act_high, dtype=np.float64)
    center, scale = (high + low) / 2.0, (high - low) / 2.0
    seed = int(rng.integers(0, 2**62))
    gen = torch.Generator().manual_seed(seed)  # replay sampling and smoothing noise

    linear = None if cfg.bf16 else _products()  # bf16: autocast's products
    # Actor: the MLPPolicy architecture in torch; twin critics Q(norm(obs), action in [-1, 1]).
    actor = to_torch_module(init_mlp(obs_dim, act_dim, cfg.hidden, low, high, rng))
    with torch.random.fork_rng():  # nn.Linear initialises from the global generator
        torch.manual_seed(seed)
        critic = TwinCritic(obs_dim + act_dim, cfg.hidden, linear=linear)
    actor_target, critic_target = copy.deepcopy(actor), critic.copy()
    actor_target.requires_grad_(False)
    fused = _fused_adam()
    q_optimizer = torch.optim.Adam(critic.parameters(), lr=cfg.critic_lr, **fused)
    actor_optimizer = torch.optim.Adam(actor.parameters(), lr=cfg.actor_lr, **fused)
    online = [*actor.parameters(), *critic.parameters()]
    targets = [*actor_target.parameters(), *critic_target.parameters()]
    t_center = torch.as_tensor(center, dtype=torch.float32)
    t_scale = torch.as_tensor(scale, dtype=torch.float32)
    t_low, t_high = actor.act_low, actor.act_high

    def autocast() -> Any:
        return torch.autocast("cpu", dtype=torch.bfloat16, enabled=cfg.bf16)

    def actor_body(net: Any, x: Any) -> Any:  # the actor of normalised observations
        if linear is None:
            return net.body(x)
        last = len(net.layers) - 1
        for i, layer in enumerate(net.layers):
            x = linear[0](x, layer.weight, layer.bias, i < last)
        return t_low + (torch.tanh(x) + 1.0) * 0.5 * (t_high - t_low)

    def update(step: int) -> None:
        # each batch is normalised once, for the actors and the critics (the targets'
        # statistics are the online actor's: both are fitted from the same warm-up)
        obs, act, rew, next_obs, term = rb.sample(cfg.batch_size, gen)
        obs_n = (obs - actor.obs_mean) / actor.obs_std
        with torch.no_grad(), autocast():
            next_n = (next_obs - actor.obs_mean) / actor.obs_std
            noise = torch.randn(act.shape, generator=gen) * cfg.policy_noise
            noise = noise.clamp(-cfg.noise_clip, cfg.noise_clip) * t_scale
            next_act = actor_body(actor_target, next_n) + noise
            next_act = torch.maximum(torch.minimum(next_act, t_high), t_low)
            q_next = critic_target(torch.cat([next_n, (next_act - t_center) / t_scale], 1))
            y = rew + (1.0 - term) * cfg.gamma * q_next.min(0).values.float()
        with autocast():  # the sum of the two critics' mean squared errors
            q = critic(torch.cat([obs_n, (act - t_center) / t_scale], 1))
            q_loss = (q.float() - y).square().mean(1).sum()
        q_optimizer.zero_grad()
        q_loss.backward()
        q_optimizer.step()

        if step % cfg.policy_delay == 0:
            with autocast():
                pi = (actor_body(actor, obs_n) - t_center) / t_scale
                actor_loss = -critic.q1(torch.cat([obs_n, pi], 1)).float().mean()
            actor_optimizer.zero_grad()
            actor_loss.backward()
            actor_optimizer.step()
            with torch.no_grad():  # target <- target + tau (online - target)
                torch._foreach_lerp_(targets, online, cfg.tau)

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
