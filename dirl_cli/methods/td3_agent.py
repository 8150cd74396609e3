"""TD3 as a steppable agent, for methods that own their rollout loop (QRM, CRM, HRM).

:func:`dirl_cli.algos.td3.learn` trains on an :class:`~dirl_cli.envs.edge.EdgeTask` and
runs its own episodes; the reward-machine methods step a product of the simulator and a
machine instead, and add more than one experience per real step (CRM's counterfactuals,
HRM's option experiences). So this module keeps TD3's update (twin critics with the
minimum as target, target policy smoothing, delayed actor updates, soft targets) behind
``act`` / ``add`` / ``train``, built from the pieces of ``algos/td3.py`` (its replay buffer,
critic, Adam settings and actor conversion), with a complete state for exact resumption:
networks, optimiser moments, the replay buffer and the torch generator.

Observation normalisation: only the first ``norm_dims`` coordinates (the environment's
features) are normalised, with mean/std fixed once from the warm-up experience; the
one-hot machine-state or option columns appended after them stay as they are (a column
constant in the warm-up would otherwise be divided by the std floor).
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from dirl_cli.algos.nets import MLPPolicy, init_mlp, to_torch_module
from dirl_cli.algos.td3 import ReplayBuffer, TD3Config, _fused_adam, actor_to_policy


def _critic(in_dim: int, hidden: tuple[int, ...]) -> Any:
    """One Q network as a torch module (the agent keeps Q1 and Q2 as two modules, so that
    its saved state is two plain state dicts)."""
    import torch

    layers: list[Any] = []
    for width in hidden:
        layers += [torch.nn.Linear(in_dim, width), torch.nn.ReLU()]
        in_dim = width
    layers.append(torch.nn.Linear(in_dim, 1))
    return torch.nn.Sequential(*layers)


class TD3Agent:
    """TD3 on observations (n, obs_dim) and actions in [low, high]."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        low: np.ndarray,
        high: np.ndarray,
        cfg: TD3Config,
        rng: np.random.Generator,
        norm_dims: int,
    ):
        import torch

        self.cfg, self.norm_dims = cfg, norm_dims
        self.low = np.asarray(low, dtype=np.float64)
        self.high = np.asarray(high, dtype=np.float64)
        self.center, self.scale = (self.high + self.low) / 2.0, (self.high - self.low) / 2.0
        seed = int(rng.integers(0, 2**62))
        self.gen = torch.Generator().manual_seed(seed)
        self.actor = to_torch_module(init_mlp(obs_dim, act_dim, cfg.hidden, low, high, rng))
        with torch.random.fork_rng():  # nn.Linear initialises from the global generator
            torch.manual_seed(seed)
            self.qf1 = _critic(obs_dim + act_dim, cfg.hidden)
            self.qf2 = _critic(obs_dim + act_dim, cfg.hidden)
        self.actor_t, self.qf1_t, self.qf2_t = (
            copy.deepcopy(m) for m in (self.actor, self.qf1, self.qf2)
        )
        for m in (self.actor_t, self.qf1_t, self.qf2_t):
            m.requires_grad_(False)
        self.q_params = [*self.qf1.parameters(), *self.qf2.parameters()]
        self.q_opt = torch.optim.Adam(self.q_params, lr=cfg.critic_lr, **_fused_adam())
        self.a_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.actor_lr, **_fused_adam())
        self.online = [*self.actor.parameters(), *self.q_params]
        self.targets = [
            *self.actor_t.parameters(), *self.qf1_t.parameters(), *self.qf2_t.parameters()
        ]  # fmt: skip
        self.t_center = torch.as_tensor(self.center, dtype=torch.float32)
        self.t_scale = torch.as_tensor(self.scale, dtype=torch.float32)
        self.rb = ReplayBuffer(cfg.buffer_size, obs_dim, act_dim)
        self.grad_steps = 0
        self.normalized = False

    # ------------------------------------------------------------------ acting, storing

    def act(self, obs: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """Actions for ``obs`` (n, obs_dim); with ``rng``, plus the exploration noise."""
        import torch

        with torch.no_grad():
            a = self.actor(torch.as_tensor(obs, dtype=torch.float32)).double().numpy()
        if rng is not None:
            a = a + rng.normal(0.0, self.cfg.exploration_noise, size=a.shape) * self.scale
            a = np.clip(a, self.low, self.high)
        return a

    def add(self, obs, act, rew, next_obs, term) -> None:
        self.rb.add(obs, act, rew, next_obs, np.asarray(term, dtype=np.float64))

    def fit_normalizer(self) -> None:
        """Fix the feature columns' mean/std to those of the buffer (once, after warm-up)."""
        d = self.norm_dims
        seen = self.rb.obs[: self.rb.size, :d]
        for m in (self.actor, self.actor_t):
            m.obs_mean[:d] = seen.mean(0)
            m.obs_std[:d] = seen.std(0, correction=0).clamp_min(self.cfg.obs_std_floor)
        self.normalized = True

    # ------------------------------------------------------------------ learning

    def _q_input(self, obs: Any, act: Any) -> Any:
        import torch

        a = self.actor
        return torch.cat([(obs - a.obs_mean) / a.obs_std, (act - self.t_center) / self.t_scale], 1)

    def train(self, steps: int) -> None:
        """``steps`` critic updates (and every ``policy_delay``-th an actor update)."""
        if self.cfg.normalize_obs and not self.normalized:
            self.fit_normalizer()
        for _ in range(steps):
            self.grad_steps += 1
            self._update()

    def _update(self) -> None:
        import torch
        import torch.nn.functional as F

        cfg = self.cfg
        obs, act, rew, next_obs, term = self.rb.sample(cfg.batch_size, self.gen)
        with torch.no_grad():
            noise = torch.randn(act.shape, generator=self.gen) * cfg.policy_noise
            noise = noise.clamp(-cfg.noise_clip, cfg.noise_clip) * self.t_scale
            hi, lo = self.actor.act_high, self.actor.act_low
            next_act = torch.maximum(torch.minimum(self.actor_t(next_obs) + noise, hi), lo)
            x_next = self._q_input(next_obs, next_act)
            q_next = torch.min(self.qf1_t(x_next), self.qf2_t(x_next)).squeeze(1)
            y = rew + (1.0 - term) * cfg.gamma * q_next
        x = self._q_input(obs, act)
        q_loss = F.mse_loss(self.qf1(x).squeeze(1), y) + F.mse_loss(self.qf2(x).squeeze(1), y)
        self.q_opt.zero_grad()
        q_loss.backward()
        self.q_opt.step()
        if self.grad_steps % cfg.policy_delay == 0:
            self.qf1.requires_grad_(False)
            actor_loss = -self.qf1(self._q_input(obs, self.actor(obs))).mean()
            self.a_opt.zero_grad()
            actor_loss.backward()
            self.a_opt.step()
            self.qf1.requires_grad_(True)
            with torch.no_grad():
                for target, param in zip(self.targets, self.online, strict=True):
                    target.lerp_(param, cfg.tau)

    def policy(self) -> MLPPolicy:
        """The deterministic actor as a numpy :class:`MLPPolicy`."""
        return actor_to_policy(self.actor, self.low, self.high)

    # ------------------------------------------------------------------ state

    _MODULES = ("actor", "qf1", "qf2", "actor_t", "qf1_t", "qf2_t")

    def state(self) -> dict[str, Any]:
        """Every tensor needed to continue exactly (a flat dict for ``torch.save``)."""
        import torch

        out: dict[str, Any] = {}
        for name in self._MODULES:
            for k, v in getattr(self, name).state_dict().items():
                out[f"{name}.{k}"] = v.clone()
        for name in ("q_opt", "a_opt"):
            for i, st in getattr(self, name).state_dict()["state"].items():
                for k, v in st.items():
                    out[f"{name}.{i}.{k}"] = torch.as_tensor(v).clone()
        n = self.rb.size
        for k in ("obs", "act", "rew", "next_obs", "term"):
            out[f"rb.{k}"] = getattr(self.rb, k)[:n].clone()
        out["rb.ptr_size"] = torch.tensor([self.rb.ptr, self.rb.size], dtype=torch.int64)
        out["gen"] = self.gen.get_state()
        out["counters"] = torch.tensor([self.grad_steps, int(self.normalized)], dtype=torch.int64)
        return out

    def load_state(self, t: dict[str, Any]) -> None:
        """Restore :meth:`state` (raises KeyError or RuntimeError when it does not fit); the
        arrays may be numpy (a safetensors checkpoint) or torch tensors."""
        import torch

        t = {k: torch.as_tensor(v) for k, v in t.items()}
        for name in self._MODULES:
            mod = getattr(self, name)
            keys = mod.state_dict().keys()
            mod.load_state_dict({k: t[f"{name}.{k}"] for k in keys})
        for name in ("q_opt", "a_opt"):
            opt = getattr(self, name)
            sd = opt.state_dict()
            params = [i for g in sd["param_groups"] for i in g["params"]]
            prefix = f"{name}."
            if any(k.startswith(prefix) for k in t):
                sd["state"] = {
                    i: {k: t[f"{prefix}{i}.{k}"] for k in ("step", "exp_avg", "exp_avg_sq")}
                    for i in params
                }
                opt.load_state_dict(sd)
        ptr, size = (int(x) for x in t["rb.ptr_size"])
        for k in ("obs", "act", "rew", "next_obs", "term"):
            buf = getattr(self.rb, k)
            if t[f"rb.{k}"].shape[1:] != buf.shape[1:] or size > len(buf):
                raise RuntimeError(f"replay buffer `{k}` does not fit")
            buf[:size] = t[f"rb.{k}"]
        self.rb.ptr, self.rb.size = ptr, size
        self.gen.set_state(t["gen"])
        grad_steps, normalized = (int(x) for x in t["counters"])
        self.grad_steps, self.normalized = grad_steps, bool(normalized)
