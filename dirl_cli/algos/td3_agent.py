"""TD3 as a steppable agent in numpy, for methods that own their rollout loop (QRM, CRM, HRM).

:func:`dirl_cli.algos.td3.learn` trains on an :class:`~dirl_cli.envs.edge.EdgeTask` and
runs its own episodes; the reward-machine methods step a product of the simulator and a
machine instead, and add more than one experience per real step (CRM's counterfactuals,
HRM's option experiences). So this module keeps TD3's update (twin critics with the
minimum as target, target policy smoothing, delayed actor updates, soft targets) behind
``act`` / ``add`` / ``train``, with a complete state for exact resumption: networks,
optimiser moments, the replay buffer and the random generator.

Why numpy and not torch: these networks are tiny (2 x 30 ReLU, batch 100, or 100 x the
machine's states for CRM/HRM), so an update is a few dozen small operations whose cost is
the per-operation overhead, lower in numpy than in torch (measured:
docs/reward-machine-methods.md). The forward and backward passes are written out by hand on
flat parameter vectors (:mod:`dirl_cli.algos.numpy_nn`). The update is the same algorithm as ``algos/td3.py`` (Fetch's
TD3, which stays torch: at 256 x 256 it is arithmetic-bound) and is checked against
torch autograd + ``torch.optim.Adam`` in ``tests/algos/test_td3_agent.py``.
Its settings are :class:`~dirl_cli.algos.td3.TD3Update` (no torch threads, no bf16).

Layout: weights are (out, in) as in torch and :class:`~dirl_cli.algos.nets.MLPPolicy`.
The twin critics are one stack: layer i of Q1 and Q2 is a (2, out, in) weight and a
(2, out) bias, so each layer of the pair is one batched matrix product.

Observation normalisation: only the first ``norm_dims`` coordinates (the environment's
features) are normalised, with mean/std fixed once from the warm-up experience; the
one-hot machine-state or option columns appended after them stay as they are (a column
constant in the warm-up would otherwise be divided by the std floor).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dirl_cli.algos.nets import MLPPolicy, init_mlp
from dirl_cli.algos.numpy_nn import (
    F32,
    Adam,
    ReplayBuffer,
    array_to_pcg64,
    fitted,
    layer_views,
    n_params,
    pcg64_to_array,
    stack_backward,
    stack_forward,
)
from dirl_cli.algos.td3 import TD3Update

# ---------------------------------------------------------------------------------------
# The agent


class TD3Agent:
    """TD3 on observations (n, obs_dim) and actions in [low, high]."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        low: np.ndarray,
        high: np.ndarray,
        cfg: TD3Update,
        rng: np.random.Generator,
        norm_dims: int,
    ):
        self.cfg, self.norm_dims = cfg, norm_dims
        self.obs_dim, self.act_dim = obs_dim, act_dim
        self.low = np.asarray(low, dtype=np.float64)
        self.high = np.asarray(high, dtype=np.float64)
        self.center, self.scale = (self.high + self.low) / 2.0, (self.high - self.low) / 2.0
        self.low32, self.high32 = self.low.astype(F32), self.high.astype(F32)
        self.span32 = (self.high32 - self.low32) * F32(0.5)  # d action / d tanh
        self.center32, self.scale32 = self.center.astype(F32), self.scale.astype(F32)
        self.tanh_gain = self.span32 / self.scale32  # d (scaled action) / d tanh
        seed = int(rng.integers(0, 2**62))
        self.gen = np.random.Generator(np.random.PCG64(seed))  # replay sampling, smoothing noise

        self.a_dims = [obs_dim, *cfg.hidden, act_dim]
        self.q_dims = [obs_dim + act_dim, *cfg.hidden, 1]
        init = init_mlp(obs_dim, act_dim, cfg.hidden, low, high, rng)  # as algos/td3.py
        self.pa = np.zeros(n_params(self.a_dims), dtype=F32)
        for (w, b), w0, b0 in zip(
            self.actor_layers(self.pa), init.weights, init.biases, strict=True
        ):
            w[:], b[:] = w0, b0
        self.pq = np.zeros(n_params(self.q_dims, 2), dtype=F32)
        for w, b in self.critic_layers(self.pq):  # torch.nn.Linear's default fan-in uniform
            bound = 1.0 / np.sqrt(w.shape[-1])
            w[:] = self.gen.uniform(-bound, bound, size=w.shape)
            b[:] = self.gen.uniform(-bound, bound, size=b.shape)
        self.pa_t, self.pq_t = self.pa.copy(), self.pq.copy()
        self.a_opt, self.q_opt = Adam(self.pa, cfg.actor_lr), Adam(self.pq, cfg.critic_lr)
        self.ga, self.gq = np.zeros_like(self.pa), np.zeros_like(self.pq)
        self.obs_mean = np.zeros(obs_dim, dtype=F32)
        self.obs_std = np.ones(obs_dim, dtype=F32)
        self._views()
        self.rb = ReplayBuffer(cfg.buffer_size, obs_dim, act_dim)
        self.grad_steps = 0
        self.normalized = False
        self._ones_row = np.ones((1, cfg.batch_size), dtype=F32)

    def actor_layers(self, flat: np.ndarray):
        return layer_views(flat, self.a_dims)

    def critic_layers(self, flat: np.ndarray):
        return layer_views(flat, self.q_dims, stack=2)

    def _views(self) -> None:
        """The layer views of every flat vector (rebuilt only if a vector is replaced)."""
        self.actor = self.actor_layers(self.pa)
        self.actor_t = self.actor_layers(self.pa_t)
        self.critic = self.critic_layers(self.pq)
        self.critic_t = self.critic_layers(self.pq_t)
        self.actor_g = self.actor_layers(self.ga)
        self.critic_g = self.critic_layers(self.gq)

    # ------------------------------------------------------------------ networks

    def _norm(self, obs: np.ndarray) -> np.ndarray:
        """The actor's and critics' view of observations: (obs - mean) / std (float32)."""
        x = obs - self.obs_mean
        x /= self.obs_std
        return x

    def _actor(self, layers, x: np.ndarray, keep: list | None = None) -> np.ndarray:
        """Actions (float32) of the actor ``layers`` for normalised observations ``x``; with
        ``keep``, each layer's input and the tanh output are appended to it (for the
        backward pass)."""
        last = len(layers) - 1
        for i, (w, b) in enumerate(layers):
            if keep is not None:
                keep.append(x)
            x = x @ w.T
            x += b
            if i < last:
                np.maximum(x, F32(0.0), out=x)
        np.tanh(x, out=x)
        if keep is not None:
            keep.append(x)
        return self.low32 + (x + F32(1.0)) * self.span32

    def _q_input(self, x: np.ndarray, act: np.ndarray) -> np.ndarray:
        """The critics' input: normalised observations ``x`` and actions scaled to [-1, 1]."""
        a = act - self.center32
        a /= self.scale32
        return np.concatenate([x, a], axis=1)

    def _critic(self, layers, x: np.ndarray, keep: list | None = None) -> np.ndarray:
        """Q1 and Q2 of the rows of ``x`` (batch, in), shape (2, batch); ``keep`` collects
        each layer's input (the first is ``x`` itself, shared by both critics)."""
        return stack_forward(layers, x, keep)[:, :, 0]

    # ------------------------------------------------------------------ acting, storing

    def act(self, obs: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """Actions for ``obs`` (n, obs_dim); with ``rng``, plus the exploration noise."""
        a = self._actor(self.actor, self._norm(np.asarray(obs, dtype=F32))).astype(np.float64)
        if rng is not None:
            a = a + rng.normal(0.0, self.cfg.exploration_noise, size=a.shape) * self.scale
            # np.clip (measured: docs/benchmarks.md, "The reward-machine methods' numpy TD3")
            np.minimum(np.maximum(a, self.low, out=a), self.high, out=a)
        return a

    def add(self, obs, act, rew, next_obs, term) -> None:
        self.rb.add(obs, act, rew, next_obs, term)

    def fit_normalizer(self) -> None:
        """Fix the feature columns' mean/std to those of the buffer (once, after warm-up)."""
        d = self.norm_dims
        seen = self.rb.data[: self.rb.size, :d]
        self.obs_mean[:d] = seen.mean(0, dtype=np.float64)
        self.obs_std[:d] = np.maximum(seen.std(0, dtype=np.float64), self.cfg.obs_std_floor)
        self.normalized = True

    # ------------------------------------------------------------------ learning

    def train(self, steps: int) -> None:
        """``steps`` critic updates (and every ``policy_delay``-th an actor update)."""
        if self.cfg.normalize_obs and not self.normalized:
            self.fit_normalizer()
        for _ in range(steps):
            self.grad_steps += 1
            self._update()

    def _update(self) -> None:
        cfg = self.cfg
        obs, act, rew, next_obs, term = self.rb.sample(cfg.batch_size, self.gen)
        noise = self.gen.standard_normal(act.shape, dtype=F32) * F32(cfg.policy_noise)
        np.minimum(
            np.maximum(noise, F32(-cfg.noise_clip), out=noise), F32(cfg.noise_clip), out=noise
        )
        noise *= self.scale32
        x_next = self._norm(next_obs)
        next_act = self._actor(self.actor_t, x_next)
        next_act += noise
        np.minimum(np.maximum(next_act, self.low32, out=next_act), self.high32, out=next_act)
        q_next = self._critic(self.critic_t, self._q_input(x_next, next_act)).min(0)
        q_next *= F32(cfg.gamma)
        y = F32(1.0) - term
        y *= q_next
        y += rew
        x = self._norm(obs)
        self.critic_step(self._q_input(x, act), y)
        if self.grad_steps % cfg.policy_delay == 0:
            self.actor_step(x)
            tau = F32(cfg.tau)  # target <- target + tau (online - target)
            for target, online in ((self.pa_t, self.pa), (self.pq_t, self.pq)):
                diff = online - target
                diff *= tau
                target += diff

    def _ones(self, n: int) -> np.ndarray:
        """A (1, n) row of ones: ``ones @ g`` sums over the batch (measured faster than
        ``g.sum``: docs/benchmarks.md, "The reward-machine methods' numpy TD3")."""
        if self._ones_row.shape[1] != n:
            self._ones_row = np.ones((1, n), dtype=F32)
        return self._ones_row

    def critic_grad(self, x: np.ndarray, y: np.ndarray) -> None:
        """Gradient of the sum of both critics' mean squared errors on critic inputs ``x``
        and targets ``y`` into ``gq``."""
        keep: list[np.ndarray] = []
        err = self._critic(self.critic, x, keep) - y  # (2, batch)
        err *= F32(2.0 / len(y))
        # d loss / d output, (2, batch, 1)
        stack_backward(self.critic, self.critic_g, keep, err[:, :, None], self._ones(len(y)))

    def critic_step(self, x: np.ndarray, y: np.ndarray) -> None:
        self.critic_grad(x, y)
        self.q_opt.step(self.gq)

    def actor_grad(self, x: np.ndarray) -> None:
        """Gradient of -mean Q1(x, actor(x)) on normalised observations ``x`` with respect
        to the actor into ``ga`` (the critic is held fixed)."""
        keep: list[np.ndarray] = []
        act = self._actor(self.actor, x, keep)
        h = self._q_input(x, act)
        q1 = [(w[0], b[0]) for w, b in self.critic]
        inputs = []
        for i, (w, b) in enumerate(q1):
            inputs.append(h)
            h = h @ w.T
            h += b
            if i < len(q1) - 1:
                np.maximum(h, F32(0.0), out=h)
        g = np.full((len(x), 1), F32(-1.0 / len(x)), dtype=F32)
        for i in range(len(q1) - 1, 0, -1):
            g = g @ q1[i][0]
            g *= inputs[i] > 0
        g = g @ q1[0][0][:, self.obs_dim :]  # d loss / d scaled action: its columns only
        g *= self.tanh_gain  # d loss / d tanh output
        tanh, ones = keep[-1], self._ones(len(x))
        g *= F32(1.0) - tanh * tanh  # d loss / d pre-tanh output
        for i in range(len(self.actor) - 1, -1, -1):
            (w, _), (gw, gb), h = self.actor[i], self.actor_g[i], keep[i]
            np.matmul(g.T, h, out=gw)
            np.matmul(ones, g, out=gb[None, :])
            if i:
                g = g @ w
                g *= h > 0

    def actor_step(self, x: np.ndarray) -> None:
        self.actor_grad(x)
        self.a_opt.step(self.ga)

    def policy(self) -> MLPPolicy:
        """The deterministic actor as a numpy :class:`MLPPolicy` (float64 copies of the
        float32 weights, as ``algos.td3.actor_to_policy`` makes them)."""
        return MLPPolicy(
            weights=[w.astype(np.float64) for w, _ in self.actor],
            biases=[b.astype(np.float64) for _, b in self.actor],
            obs_mean=self.obs_mean.astype(np.float64),
            obs_std=self.obs_std.astype(np.float64),
            act_low=self.low.copy(),
            act_high=self.high.copy(),
            activation="relu",
        )

    # ------------------------------------------------------------------ state

    _VECTORS = ("pa", "pa_t", "pq", "pq_t")
    TORCH_KEYS = ("gen", "qf1.0.weight", "q_opt.0.exp_avg")  # the torch agent's format

    def state(self) -> dict[str, np.ndarray]:
        """Every array needed to continue exactly: a flat dict of contiguous numpy arrays
        (what a safetensors checkpoint holds)."""
        out = {f"td3.{k}": getattr(self, k).copy() for k in self._VECTORS}
        for name in ("a_opt", "q_opt"):
            opt = getattr(self, name)
            out[f"td3.{name}.m"], out[f"td3.{name}.v"] = opt.m.copy(), opt.v.copy()
        out["td3.obs_mean"], out["td3.obs_std"] = self.obs_mean.copy(), self.obs_std.copy()
        out["td3.rb"] = self.rb.data[: self.rb.size].copy()
        out["td3.counters"] = np.array(
            [self.rb.ptr, self.rb.size, self.grad_steps, int(self.normalized),
             self.a_opt.steps, self.q_opt.steps], dtype=np.int64,
        )  # fmt: skip
        out["td3.gen"] = pcg64_to_array(self.gen)
        return out

    def load_state(self, t: dict[str, Any]) -> None:
        """Restore :meth:`state`; raises ValueError or KeyError when it does not fit (a
        checkpoint of the torch agent of earlier versions cannot be continued exactly)."""
        if any(k in t for k in self.TORCH_KEYS):
            raise ValueError(
                "written by the torch TD3 agent of an earlier dirl, which cannot be continued "
                "exactly; train the task again in a new run"
            )

        def fit(key: str, like: np.ndarray, n_rows: int | None = None) -> np.ndarray:
            return fitted(t, key, like, n_rows)

        for k in self._VECTORS:
            getattr(self, k)[:] = fit(f"td3.{k}", getattr(self, k))
        for name in ("a_opt", "q_opt"):
            opt = getattr(self, name)
            opt.m[:], opt.v[:] = fit(f"td3.{name}.m", opt.m), fit(f"td3.{name}.v", opt.v)
        self.obs_mean[:] = fit("td3.obs_mean", self.obs_mean)
        self.obs_std[:] = fit("td3.obs_std", self.obs_std)
        c = fit("td3.counters", np.zeros(6, dtype=np.int64))
        ptr, size = int(c[0]), int(c[1])
        if not (0 <= size <= self.rb.capacity and 0 <= ptr < self.rb.capacity):
            raise ValueError(f"a replay buffer of {size} rows does not fit {self.rb.capacity}")
        self.rb.data[:size] = fit("td3.rb", self.rb.data, size)
        self.rb.ptr, self.rb.size = ptr, size
        self.grad_steps, self.normalized = int(c[2]), bool(c[3])
        self.a_opt.steps, self.q_opt.steps = int(c[4]), int(c[5])
        array_to_pcg64(self.gen, fit("td3.gen", np.zeros(6, dtype=np.uint64)))
