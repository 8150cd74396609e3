"""HRM's controller as a DQN over options (the reference code's), in numpy.

The input is the environment's features with a one-hot of the machine state u appended;
the output is one Q-value per option, and options whose edge does not leave u are masked
(never chosen, never the max of a target). One experience per controller decision: the
features and u where the option was chosen, the option, its discounted machine return R
over its k steps, the features and u' where it stopped, and the bootstrap factor gamma^k
(0 when u' is the terminal state or the sink). The target is the SMDP one,

    y = R + gamma^k max_{o' valid at u'} Q_target(s', u', o'),

with a Huber loss on Q(s, u, o) - y and each parameter tensor's gradient clipped to norm
``dqn_grad_clip`` before an Adam step, as the OpenAI baselines DQN the reference calls
(``grad_norm_clipping=10``, ``huber_loss``; plain max target, no double Q). One update per
decision once ``dqn_learning_starts`` decisions are stored, a copy into the target network
every ``dqn_target_every`` updates. Exploration (epsilon-greedy) stays with the caller.

The network, its forward and backward passes and Adam are the numpy pieces the TD3 agent
uses too (:mod:`dirl_cli.algos.numpy_nn`): one flat float32 parameter vector, a stack of
one MLP, so this file holds only what a DQN adds. Features are fed as they are (the reference
did not normalise the controller's input either).
"""

from __future__ import annotations

from typing import Any

import numpy as np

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


def q_values(layers, obs: np.ndarray, u: np.ndarray, n_states: int) -> np.ndarray:
    """Q-values (n, options) of the network ``layers`` at features ``obs`` and states ``u``."""
    x = np.zeros((len(obs), obs.shape[1] + n_states), dtype=F32)
    x[:, : obs.shape[1]] = obs
    x[np.arange(len(u)), obs.shape[1] + np.asarray(u, dtype=np.int64)] = 1.0
    return stack_forward(layers, x)[0]


def greedy(q: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """The valid option of highest value in each row (rows of ``valid`` must have one)."""
    return np.where(valid, q, -np.inf).argmax(axis=1)


class DQNController:
    """The controller's network, target network, Adam, replay buffer and sampling generator."""

    def __init__(self, obs_dim: int, valid: np.ndarray, cfg: Any, rng: np.random.Generator):
        self.cfg, self.obs_dim, self.valid = cfg, obs_dim, valid
        self.n_states, self.n_opt = valid.shape
        self.in_dim = obs_dim + self.n_states
        self.dims = [self.in_dim, *cfg.dqn_hidden, self.n_opt]
        self.gen = np.random.Generator(np.random.PCG64(int(rng.integers(0, 2**62))))
        self.p = np.zeros(n_params(self.dims, 1), dtype=F32)
        for w, b in layer_views(self.p, self.dims, 1):  # torch.nn.Linear's default fan-in uniform
            bound = 1.0 / np.sqrt(w.shape[-1])
            w[:] = self.gen.uniform(-bound, bound, size=w.shape)
            b[:] = self.gen.uniform(-bound, bound, size=b.shape)
        self.p_t, self.g = self.p.copy(), np.zeros_like(self.p)
        self.net = layer_views(self.p, self.dims, 1)
        self.net_t = layer_views(self.p_t, self.dims, 1)
        self.grads = layer_views(self.g, self.dims, 1)
        self.opt = Adam(self.p, cfg.dqn_lr)
        # rows: x, (option, gamma^k), R, x', (gamma^k or 0): ReplayBuffer's five columns
        self.rb = ReplayBuffer(cfg.dqn_buffer, self.in_dim, 2)
        self.updates = 0
        self._ones = np.ones((1, cfg.dqn_batch), dtype=F32)

    def _x(self, obs: np.ndarray, u: int) -> np.ndarray:
        x = np.zeros((1, self.in_dim), dtype=F32)
        x[0, : self.obs_dim] = obs.reshape(-1)
        x[0, self.obs_dim + u] = 1.0
        return x

    def choose(self, obs: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Greedy options at features ``obs`` (n, obs_dim) and live states ``u`` (n,)."""
        q = q_values(self.net, np.asarray(obs, dtype=F32), u, self.n_states)
        return greedy(q, self.valid[u])

    def add(self, obs, u: int, o: int, ret: float, disc: float, obs2, u2: int, ended: bool):
        """Store one decision and, once past the warm-up, take one update."""
        boot = 0.0 if ended else disc
        self.rb.add(
            self._x(obs, u), np.array([[o, boot]]), np.array([ret]), self._x(obs2, u2),
            np.array([boot]),
        )  # fmt: skip
        if self.rb.size >= self.cfg.dqn_learning_starts:
            self.update()

    def update(self) -> None:
        cfg = self.cfg
        x, act, ret, x2, boot = self.rb.sample(cfg.dqn_batch, self.gen)
        o = act[:, 0].astype(np.int64)
        u2 = x2[:, self.obs_dim :].argmax(axis=1)
        q2 = np.where(self.valid[u2], stack_forward(self.net_t, x2)[0], -np.inf).max(axis=1)
        y = ret + np.where(boot > 0, boot * np.where(np.isfinite(q2), q2, 0.0), 0.0)
        keep: list[np.ndarray] = []
        q = stack_forward(self.net, x, keep)[0]
        rows = np.arange(len(o))
        err = q[rows, o] - y.astype(F32)
        g = np.zeros((1, *q.shape), dtype=F32)  # d mean Huber / d output: only the chosen option
        g[0, rows, o] = np.clip(err, -1.0, 1.0) / F32(len(o))
        stack_backward(self.net, self.grads, keep, g, self._ones)
        for gw, gb in self.grads:  # tf.clip_by_norm on each tensor, as baselines does
            for t in (gw, gb):
                norm = float(np.sqrt(np.dot(t.ravel(), t.ravel())))
                if norm > cfg.dqn_grad_clip:
                    t *= F32(cfg.dqn_grad_clip / norm)
        self.opt.step(self.g)
        self.updates += 1
        if self.updates % cfg.dqn_target_every == 0:
            self.p_t[:] = self.p

    # ------------------------------------------------------------------ state

    def state(self) -> dict[str, np.ndarray]:
        return {
            "dqn.p": self.p.copy(),
            "dqn.p_t": self.p_t.copy(),
            "dqn.m": self.opt.m.copy(),
            "dqn.v": self.opt.v.copy(),
            "dqn.rb": self.rb.data[: self.rb.size].copy(),
            "dqn.counters": np.array(
                [self.rb.ptr, self.rb.size, self.updates, self.opt.steps], dtype=np.int64
            ),
            "dqn.gen": pcg64_to_array(self.gen),
        }

    def load_state(self, t: dict[str, Any]) -> None:
        """Restore :meth:`state`; ValueError or KeyError when it does not fit."""

        def fit(key: str, like: np.ndarray, n_rows: int | None = None) -> np.ndarray:
            return fitted(t, key, like, n_rows)

        c = fit("dqn.counters", np.zeros(4, dtype=np.int64))
        ptr, size = int(c[0]), int(c[1])
        if not (0 <= size <= self.rb.capacity and 0 <= ptr < self.rb.capacity):
            raise ValueError(f"a replay buffer of {size} rows does not fit {self.rb.capacity}")
        self.p[:], self.p_t[:] = fit("dqn.p", self.p), fit("dqn.p_t", self.p_t)
        self.opt.m[:], self.opt.v[:] = fit("dqn.m", self.opt.m), fit("dqn.v", self.opt.v)
        self.rb.data[:size] = fit("dqn.rb", self.rb.data, size)
        self.rb.ptr, self.rb.size = ptr, size
        self.updates, self.opt.steps = int(c[2]), int(c[3])
        array_to_pcg64(self.gen, fit("dqn.gen", np.zeros(6, dtype=np.uint64)))


class DQNChooser:
    """The greedy choice of a saved controller network (for :class:`~dirl_cli.methods.hrm.OptionPolicy`)."""

    def __init__(self, params: np.ndarray, dims: list[int], valid: np.ndarray):
        self.params = np.asarray(params, dtype=F32).copy()
        self.layers = layer_views(self.params, dims, 1)
        self.valid, self.n_states = valid, valid.shape[0]

    def __call__(self, obs: np.ndarray, u: np.ndarray) -> np.ndarray:
        q = q_values(self.layers, np.asarray(obs, dtype=F32), u, self.n_states)
        return greedy(q, self.valid[u])
