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

With ``stop_success`` set (off by default, as in the paper's Fetch runs), it stops early
as DQN does (:mod:`dirl_cli.algos.dqn`): every ``check_every`` iterations, once a fifth of
the last 100 training episodes succeeded, the deterministic actor is rolled out
``check_episodes`` times and training stops when it passes; it returns the checked actor
that came nearest to passing, stops once ``stall_checks`` checks in a row came no nearer,
and gives up as ARS does (``giveup_window``). A weak path edge's retry on a world with
continuous actions learns this way (:func:`dirl_cli.methods.edges.weak_retry_learner`).

Experience comes one episode at a time by default (``n_envs=1``). Torch runs with
``cfg.torch_threads`` intra-op threads (a process-wide setting, restored on return). A
gradient step (:class:`TD3Step`) is written out without autograd: the twin critics are one
batched network, each layer's forward and backward products are called directly
(:class:`Products`, :class:`MLP`: float32 through oneDNN, or bfloat16 with ``bf16``), Adam
is one fused call (:class:`Adam`), the replay buffer is one tensor sampled with one gather
and the soft target update one ``_foreach_lerp_``. Measured: docs/benchmarks.md, "Fetch
(TD3)" and "TD3 written out".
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
from dirl_cli.algos.checks import CheckedStops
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
    """Run the updates' matrix products in bfloat16 (weights, Adam and losses stay float32;
    layers at most 16 wide stay float32). Pays only on CPUs with bfloat16 units (AMX,
    AVX512-BF16): on the AVX512-BF16 development machine a Fetch gradient step takes ~0.65x
    the float32 one's time."""

    stop_success: Annotated[float, Range(0, 1, open_lo=True)] | None = None
    """Stop early once a check of the deterministic actor succeeds this often (as ARS's and
    DQN's checks); None (the paper's Fetch runs) never checks (``giveup_window`` may still
    end a run)."""
    check_every: Annotated[int, Range(1, MAX_EPISODES)] = 25
    """Iterations between checks (a check abandoned at its first batch costs
    :data:`CHECK_ROWS` episodes; all checks together at most 3 per episode of the budget,
    :data:`~dirl_cli.algos.checks.CHECKS_PER_EPISODE`)."""
    check_trigger: Annotated[float, Range(0, 1)] = 0.2
    """Check only when this fraction of the last 100 training episodes succeeded."""
    check_episodes: Annotated[int, Range(1, MAX_ROLLOUTS, why=ROLLOUTS_WHY)] = 500
    """Rollouts of the actor in a check (counted in env_steps)."""
    stall_checks: Annotated[int, Range(1, MAX_EPISODES)] | None = None
    """Stop once this many checks in a row came no nearer to passing than the best one;
    None never stops on a stall."""
    giveup_window: Annotated[int, Range(1, MAX_EPISODES)] | None = None
    """As ARS's: give up, while no training episode has succeeded, once the mean closest
    approach over the last ``giveup_window`` iterations gained less than ``giveup_gain`` of
    the remaining gap on the window before. None never gives up."""
    giveup_gain: Annotated[float, Range(0, 1e6)] = 0.005
    """Least gain that counts as progress for ``giveup_window``."""

    def episodes_per_iteration(self) -> int:
        """Edge episodes per log row: the ``n_envs`` run in lockstep (the learner seam's
        :class:`~dirl_cli.algos.base.IterationUnit`)."""
        return int(self.n_envs)

    def inert_fields(self) -> tuple[str, ...]:
        """The early-stop fields that do nothing as set (:class:`~dirl_cli.files.dataclass_yaml.
        InertFields`): every check field while ``stop_success`` is None, the give-up
        fields while ``giveup_window`` is; at the defaults all of them, so a TD3 edge keeps
        the key and streams it had before they were added."""
        off = ()
        if self.stop_success is None:
            off += (
                "stop_success",
                "check_every",
                "check_trigger",
                "check_episodes",
                "stall_checks",
            )
        if self.giveup_window is None:
            off += ("giveup_window", "giveup_gain")
        return off


CHECK_ROWS = 50
"""Episodes a check steps in lockstep (``n_envs`` is 1 by default: a check of 500 rollouts
one at a time would cost a Python step loop per episode)."""


# ---------------------------------------------------------------------------------------
# Networks and replay buffer


@functools.cache
def _onednn() -> Any:
    """oneDNN's linear (``torch.ops.mkldnn._linear_pointwise``), or None where this torch
    build has none. On the AMD development machine it runs the float32 products of a
    gradient step at about twice the rate of torch's default CPU BLAS (MKL):
    docs/benchmarks.md, "A gradient step against its FLOP bound"."""
    import torch

    try:
        lp = torch.ops.mkldnn._linear_pointwise
        lp(torch.ones(2, 3), torch.ones(4, 3), None, "none", [], "")
    except (AttributeError, NotImplementedError, RuntimeError):
        return None
    return lp


class Products:
    """The three matrix products of a layer ``y = act(x @ w.T + b)`` (``w``: (out, in), the
    ``nn.Linear`` layout) and of its backward pass, in float32 through oneDNN (torch's BLAS
    where the build has no oneDNN linear), or with ``bf16`` in bfloat16 (inputs rounded to
    bfloat16, sums in float32, results rounded to bfloat16). Layers at most
    :attr:`THIN` wide (the critics' last, the actor's) stay float32: at one to a few
    output columns the products are cheap and bfloat16 pays nothing.

    A *twin* layer (the two critics' layer i as one tensor: ``w`` (2, out, in), ``b``
    (2, 1, out)) takes inputs (2, batch, in), or (batch, in) that both critics share, and is
    one batched product (``bmm``); float32 through oneDNN runs its two halves one after the
    other (oneDNN's linear has no batched form; torch's float32 ``bmm`` is MKL's)."""

    THIN = 16

    def __init__(self, bf16: bool = False):
        import torch

        self.low = torch.bfloat16 if bf16 else torch.float32
        self.lp = _onednn()

    def dtype(self, out: int) -> Any:
        """The dtype of a layer's products (and of its input and output activations)."""
        import torch

        return torch.float32 if out <= self.THIN else self.low

    def _dnn(self, x: Any, out: int) -> bool:
        import torch

        return self.lp is not None and x.dtype == torch.float32 and out > self.THIN

    def forward(self, x: Any, w: Any, b: Any, relu: bool) -> Any:
        import torch

        act = "relu" if relu else "none"
        if w.dim() == 3:
            if x.dim() == 2:
                x = x.expand(2, *x.shape)
            if self._dnn(x, w.shape[1]):
                return torch.stack([self.lp(x[c], w[c], b[c, 0], act, [], "") for c in (0, 1)])
            y = torch.baddbmm(b, x, w.transpose(1, 2))
        elif self._dnn(x, w.shape[0]):
            return self.lp(x, w, b, act, [], "")
        else:
            y = torch.addmm(b, x, w.t())
        return y.relu_() if relu else y

    def grad_input(self, g: Any, w: Any) -> Any:
        """``g @ w``: the gradient of the layer's input from its output's ``g``."""
        import torch

        if w.dim() == 3:
            if self._dnn(g, w.shape[1]):
                return torch.stack([self.lp(g[c], w[c].t(), None, "none", [], "") for c in (0, 1)])
            return torch.bmm(g, w)
        if self._dnn(g, w.shape[0]):
            return self.lp(g, w.t(), None, "none", [], "")
        return torch.mm(g, w)

    def grad_weight(self, g: Any, x: Any) -> Any:
        """``g.T @ x``: the gradient of the layer's (out, in) weight (twin: (2, out, in))."""
        import torch

        if g.dim() == 3:
            if x.dim() == 2:
                x = x.expand(2, *x.shape)
            if self._dnn(g, g.shape[2]):
                return torch.stack(
                    [self.lp(g[c].t(), x[c].t(), None, "none", [], "") for c in (0, 1)]
                )
            return torch.bmm(g.transpose(1, 2), x)
        if self._dnn(g, g.shape[1]):
            return self.lp(g.t(), x.t(), None, "none", [], "")
        return torch.mm(g.t(), x)


class MLP:
    """Forward and backward passes of a ReLU network written out, without autograd: the
    layers' float32 weights ``ws`` ((out, in), the ``nn.Linear`` layout; twin layers: (2,
    out, in), see :class:`Products`) and biases ``bs`` are plain tensors that Adam and the
    soft target update change in place.

    :meth:`cast` takes the weights in each layer's product dtype (once per network and use:
    bfloat16 copies, or the float32 tensors themselves); :meth:`forward` returns every
    layer's input and the output (pre-activation of the last layer); :meth:`backward`
    the weight and bias gradients (float32) and, if asked, the input's."""

    def __init__(self, ws: list[Any], bs: list[Any], products: Products):
        import torch

        self.ws, self.bs, self.p = ws, bs, products
        self.dtypes = [products.dtype(w.shape[-2]) for w in ws]
        self.twin = ws[0].dim() == 3
        # the layers in a lower precision: one copy each, refreshed by cast()
        self.low = [i for i, d in enumerate(self.dtypes) if d != torch.float32]
        self.low_src = [t for i in self.low for t in (ws[i], bs[i])]
        self.low_dst = [t.to(self.dtypes[i]) for i in self.low for t in (ws[i], bs[i])]
        self.wb = list(zip(ws, bs, strict=True))
        for j, i in enumerate(self.low):
            self.wb[i] = (self.low_dst[2 * j], self.low_dst[2 * j + 1])

    def params(self) -> list[Any]:
        return [t for wb in zip(self.ws, self.bs, strict=True) for t in wb]

    def cast(self) -> list[tuple[Any, Any]]:
        """Each layer's (weight, bias) in its product dtype: the float32 tensors themselves,
        and one bfloat16 copy of the others, overwritten by the next call."""
        import torch

        if self.low:
            torch._foreach_copy_(self.low_dst, self.low_src)
        return self.wb

    def first(self) -> MLP:
        """Q1 of a twin network: its tensors are views of the pair's (trained with them)."""
        return MLP([w[0] for w in self.ws], [b[0, 0] for b in self.bs], self.p)

    def forward(self, x: Any, wb: list[tuple[Any, Any]]) -> list[Any]:
        """``[x_0, ..., x_{L-1}, y]``: each layer's input (after the previous ReLU) and the
        last layer's output, each in the dtype of the products that use it."""
        hs, last = [], len(wb) - 1
        for i, (w, b) in enumerate(wb):
            x = x.to(self.dtypes[i])
            hs.append(x)
            x = self.p.forward(x, w, b, i < last)
        hs.append(x)
        return hs

    def backward(
        self,
        hs: list[Any],
        g: Any,
        wb: list[tuple[Any, Any]],
        weights: bool = True,
        input_grad: bool = False,
    ) -> tuple[list[Any], Any]:
        """(gradients of [w_0, b_0, w_1, ...] in float32, or [] without ``weights``; the
        input's gradient or None) from ``g``, the gradient of the output ``hs[-1]``."""
        import torch

        grads: list[Any] = []
        rows = 1 if self.twin else 0  # the batch axis, summed for the bias
        for i in range(len(wb) - 1, -1, -1):
            w = wb[i][0]
            g = g.to(self.dtypes[i])
            if weights:
                gw = self.p.grad_weight(g, hs[i]).float()
                grads += [g.sum(rows, keepdim=self.twin, dtype=torch.float32), gw]  # reversed
            if i == 0 and not input_grad:
                break
            g = self.p.grad_input(g, w)
            if i > 0:  # through the ReLU that made hs[i]
                g = torch.ops.aten.threshold_backward(g, hs[i], 0.0)
        return grads[::-1], (g if input_grad else None)


def _fused_adam() -> dict[str, bool]:
    """``fused=True`` (faster CPU Adam) where torch has it (2.4 and later)."""
    import torch

    major, minor = (int(x) for x in torch.__version__.split(".")[:2])
    return {"fused": True} if (major, minor) >= (2, 4) else {}


class Adam:
    """``torch.optim.Adam(params, lr, fused=True)`` (its defaults otherwise) stepped with
    the gradients given, as that optimiser's own ``step`` computes it: one
    ``_foreach_add_`` of the step counts and one ``_fused_adam_``, without the optimiser's
    per-call bookkeeping (~0.1 ms a step on this machine). Where torch has no fused Adam
    (before 2.4), torch's optimiser itself."""

    def __init__(self, params: list[Any], lr: float):
        import torch

        self.params, self.lr = params, lr
        self.fused = bool(_fused_adam()) and hasattr(torch, "_fused_adam_")
        if not self.fused:
            self.opt = torch.optim.Adam(params, lr=lr)
            return
        self.exp_avgs = [torch.zeros_like(t) for t in params]
        self.exp_avg_sqs = [torch.zeros_like(t) for t in params]
        self.steps = [torch.tensor(0.0) for _ in params]

    def step(self, grads: list[Any]) -> None:
        import torch

        if not self.fused:
            for t, g in zip(self.params, grads, strict=True):
                t.grad = g
            self.opt.step()
            return
        torch._foreach_add_(self.steps, 1)
        torch._fused_adam_(self.params, grads, self.exp_avgs, self.exp_avg_sqs, [], self.steps,
                           lr=self.lr, beta1=0.9, beta2=0.999, weight_decay=0.0, eps=1e-8,
                           amsgrad=False, maximize=False)  # fmt: skip


def twin_critic_weights(in_dim: int, hidden: tuple[int, ...]) -> tuple[list[Any], list[Any]]:
    """(weights, biases) of the twin critics, layer i of both as one (2, out, in) weight and
    one (2, 1, out) bias, initialised as two ``torch.nn.Sequential`` critics built one after
    the other from the global torch generator (the initialisation the learner always had)."""
    import torch

    pair = []
    for _ in range(2):
        layers, d = [], in_dim
        for width in (*hidden, 1):
            layers.append(torch.nn.Linear(d, width))
            d = width
        pair.append(layers)
    ws = [torch.stack([a.weight.detach(), b.weight.detach()]) for a, b in zip(*pair, strict=True)]
    bs = [torch.stack([a.bias.detach(), b.bias.detach()])[:, None, :].contiguous()
          for a, b in zip(*pair, strict=True)]  # fmt: skip
    return ws, bs


class TD3Step:
    """One TD3 gradient step on a sampled batch: the twin critics' regression to the
    clipped double-Q target with target policy smoothing, and every ``policy_delay`` steps
    the actor's ascent on Q1 and the soft target update. The gradients are written out
    (:class:`MLP`), the same function autograd would differentiate; Adam is torch's fused
    one (:class:`Adam`), the target update one ``_foreach_lerp_``.

    ``actor`` and ``actor_target``: modules of :func:`~dirl_cli.algos.nets.to_torch_module`
    (their layers are trained in place); the twin critics live here (``critic``,
    ``critic_target``; ``q1``: views of Q1's half of ``critic``)."""

    def __init__(self, actor: Any, actor_target: Any, obs_dim: int, act_dim: int,
                 cfg: TD3Config, center: np.ndarray, scale: np.ndarray, seed: int):  # fmt: skip
        import torch

        self.cfg, self.obs_dim = cfg, obs_dim
        self.products = p = Products(cfg.bf16)
        layers = lambda m: ([x.weight.data for x in m.layers], [x.bias.data for x in m.layers])  # noqa: E731
        self.actor_module = actor
        self.actor = MLP(*layers(actor), p)
        self.actor_target = MLP(*layers(actor_target), p)
        with torch.random.fork_rng():  # nn.Linear initialises from the global generator
            torch.manual_seed(seed)
            self.critic = MLP(*twin_critic_weights(obs_dim + act_dim, tuple(cfg.hidden)), p)
        self.critic_target = MLP([w.clone() for w in self.critic.ws],
                                 [b.clone() for b in self.critic.bs], p)  # fmt: skip
        self.q1 = self.critic.first()
        critic_params = self.critic.params()
        self.q_optimizer = Adam(critic_params, cfg.critic_lr)
        self.actor_optimizer = Adam(self.actor.params(), cfg.actor_lr)
        self.online = [*self.actor.params(), *critic_params]
        self.targets = [*self.actor_target.params(), *self.critic_target.params()]
        self.center = torch.as_tensor(center, dtype=torch.float32)
        self.scale = torch.as_tensor(scale, dtype=torch.float32)
        self.low, self.high = actor.act_low, actor.act_high
        self.half_range = 0.5 * (self.high - self.low)

    @staticmethod
    def q(critic: MLP, x: Any) -> Any:
        """Q1 and Q2 of the rows of ``x`` (batch, in) by the twin ``critic``: (2, batch)."""
        return critic.forward(x, critic.cast())[-1].squeeze(2)

    def _act(self, net: MLP, wb: Any, x: Any) -> tuple[list[Any], Any, Any]:
        """(activations, tanh of the output, actions in the bounds) of normalised rows."""
        hs = net.forward(x, wb)
        t = hs[-1].float().tanh()
        return hs, t, self.low + (t + 1.0) * self.half_range

    def __call__(self, step: int, obs: Any, act: Any, rew: Any, next_obs: Any, term: Any,
                 gen: Any) -> None:  # fmt: skip
        """Gradient step number ``step`` (from 1) on the batch (``gen``: the smoothing noise)."""
        import torch

        cfg, mean, std = self.cfg, self.actor_module.obs_mean, self.actor_module.obs_std
        with torch.no_grad():
            # each batch is normalised once, for the actors and the critics (the targets'
            # statistics are the online actor's: both are fitted from the same warm-up)
            obs_n = (obs - mean) / std
            next_n = (next_obs - mean) / std
            noise = torch.randn(act.shape, generator=gen) * cfg.policy_noise
            noise = noise.clamp(-cfg.noise_clip, cfg.noise_clip) * self.scale
            _, _, next_act = self._act(self.actor_target, self.actor_target.cast(), next_n)
            next_act = torch.maximum(torch.minimum(next_act + noise, self.high), self.low)
            x_next = torch.cat([next_n, (next_act - self.center) / self.scale], 1)
            q_next = self.q(self.critic_target, x_next)
            y = rew + (1.0 - term) * cfg.gamma * torch.minimum(q_next[0], q_next[1])

            # the sum of the two critics' mean squared errors
            x = torch.cat([obs_n, (act - self.center) / self.scale], 1)
            wb = self.critic.cast()
            hs = self.critic.forward(x, wb)
            g_q = (hs[-1] - y[:, None]) * (2.0 / len(y))  # (2, batch, 1)
            grads, _ = self.critic.backward(hs, g_q, wb)
            self.q_optimizer.step(grads)

            if step % cfg.policy_delay == 0:  # the actor ascends Q1 of its own actions
                wa = self.actor.cast()
                hs_a, t, a = self._act(self.actor, wa, obs_n)
                q1 = self.q1
                wq = q1.cast()
                hs_q = q1.forward(torch.cat([obs_n, (a - self.center) / self.scale], 1), wq)
                g_q = torch.full_like(hs_q[-1], -1.0 / len(obs_n))  # d(-mean Q1)/dQ1
                _, g_x = q1.backward(hs_q, g_q, wq, weights=False, input_grad=True)
                g_pi = g_x[:, self.obs_dim :].float()
                g_out = g_pi / self.scale * self.half_range * (1.0 - t * t)  # through tanh
                grads, _ = self.actor.backward(hs_a, g_out, wa)
                self.actor_optimizer.step(grads)
                # target <- target + tau (online - target)
                torch._foreach_lerp_(self.targets, self.online, cfg.tau)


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

    # Actor: the MLPPolicy architecture in torch; twin critics Q(norm(obs), action in [-1, 1]).
    actor = to_torch_module(init_mlp(obs_dim, act_dim, cfg.hidden, low, high, rng))
    actor_target = copy.deepcopy(actor)
    actor_target.requires_grad_(False)
    train_step = TD3Step(actor, actor_target, obs_dim, act_dim, cfg, center, scale, seed)

    def update(step: int) -> None:
        train_step(step, *rb.sample(cfg.batch_size, gen), gen)

    rb = ReplayBuffer(cfg.buffer_size, obs_dim, act_dim)
    envs: dict[int, EdgeVecEnv] = {}
    # transitions: steps of edge episodes (they schedule warm-up and training); the env
    # steps reported are every step simulated, replayed path prefixes included
    transitions = grad_steps = pending = episodes_done = 0
    trained = False
    recent: list[bool] = []
    log: list[dict[str, Any]] = []
    t_sim = t_train = 0.0
    stops = CheckedStops(task, cfg, episodes)
    check_env: EdgeVecEnv | None = None

    def checker() -> EdgeVecEnv:  # built at the first check
        nonlocal check_env
        check_env = check_env or EdgeVecEnv(task, CHECK_ROWS)
        return check_env

    def spent() -> int:  # every env step simulated: training episodes and checks
        checked = check_env.steps_taken if check_env is not None else 0
        return sum(e.steps_taken for e in envs.values()) + checked

    it = 0

    while episodes_done < episodes:
        it += 1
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
            "env_steps": 0,  # after the iteration's check, below
            "transitions": transitions,
            "gradient_steps": grad_steps,
            "success_rate": float(np.mean(recent)),
            "batch_success": float(env.success.mean()),
            "sim_s": round(t_sim, 3),
            "train_s": round(t_train, 3),
            "wall_s": round(time.perf_counter() - t_start, 3),
        }
        stop = stops.after_iteration(
            row, env, it, trained, lambda: actor_to_policy(actor, low, high), rng, checker
        )
        row["env_steps"] = spent()
        log.append(row)
        if (callback is not None and callback(dict(row)) is False) or stop:
            break

    policy = stops.result(lambda: actor_to_policy(actor, low, high))
    return LearnResult(policy=policy, env_steps=spent(), log=log)
