"""The policy network shared by every learner: obs normalisation -> MLP -> tanh -> bounds.

:class:`MLPPolicy` runs in numpy (rollouts are tiny batched matrix products, where numpy
beats torch's per-call overhead); :func:`to_torch_module` builds the equivalent
``torch.nn.Module`` for export and for learners that need gradients (TD3 keeps its own
torch actor and converts with :func:`dirl_cli.algos.td3.actor_to_policy`). The saved form is a dict of
float64 arrays (a safetensors file; no torch needed) plus a JSON architecture.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

ACTIVATIONS = ("relu", "tanh")
HEADS = ("box", "heading")
"""How the network's tanh output u in [-1, 1]^k becomes an action: ``box`` scales it to
the action bounds; ``heading`` (2 actions: a speed ``v`` and a heading ``a1 = theta/(pi/2)``,
the rooms world's, moving by ``(v cos theta, v sin theta)``) reads it as the displacement
itself, clipped to the unit disc, and returns the (v, a1) that moves by it (:func:`heading`).
With ``box`` a move along the second axis needs ``a1`` at +-1, and bending it one way
needs ``a1`` just inside +1 while the other way needs the sign of both actions flipped:
going round an obstacle sideways takes a jump in the action that ARS does not find
(measured: docs/benchmarks.md, "Unseen tasks"). With ``heading`` every move is a
continuous output."""


def heading(u: np.ndarray) -> np.ndarray:
    """(n, 2) displacements (clipped to the unit disc) -> (n, 2) actions (v, theta/(pi/2))
    with ``(v cos theta, v sin theta)`` the displacement: v >= 0 exactly when u0 >= 0."""
    u = np.asarray(u, dtype=np.float64)
    r = np.sqrt(u[..., 0] ** 2 + u[..., 1] ** 2)
    c = u * (1.0 / np.maximum(r, 1.0))[..., None]  # 1 / max(r, 1) <= 1 already
    s = np.where(c[..., 0] < 0.0, -1.0, 1.0)
    xy = c * s[..., None]  # x >= 0
    out = np.empty_like(c)
    np.multiply(s, np.minimum(r, 1.0), out=out[..., 0])
    np.multiply(np.arctan2(xy[..., 1], xy[..., 0]), 2.0 / np.pi, out=out[..., 1])
    return out


@dataclass
class MLPPolicy:
    """a = low + (tanh(MLP((obs - mean) / std)) + 1) / 2 * (high - low)."""

    weights: list[np.ndarray]  # W_i with shape (out, in)
    biases: list[np.ndarray]
    obs_mean: np.ndarray
    obs_std: np.ndarray
    act_low: np.ndarray
    act_high: np.ndarray
    activation: str = "relu"
    head: str = "box"  # see HEADS

    @property
    def obs_dim(self) -> int:
        return int(self.weights[0].shape[1])

    @property
    def act_dim(self) -> int:
        return int(self.weights[-1].shape[0])

    @property
    def hidden(self) -> list[int]:
        return [int(w.shape[0]) for w in self.weights[:-1]]

    def act(self, obs: np.ndarray) -> np.ndarray:
        x = (np.asarray(obs, dtype=np.float64) - self.obs_mean) / self.obs_std
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            x = x @ w.T + b
            if i < len(self.weights) - 1:
                x = np.maximum(x, 0.0) if self.activation == "relu" else np.tanh(x)
        if self.head == "heading":
            return heading(np.tanh(x))
        return self.act_low + (np.tanh(x) + 1.0) * 0.5 * (self.act_high - self.act_low)

    def architecture(self) -> dict[str, Any]:
        arch = {
            "kind": "mlp",
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "hidden": self.hidden,
            "activation": self.activation,
        }
        if self.head != "box":  # older runs have no head: box
            arch["head"] = self.head
        return arch

    def to_state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """(named float64 arrays, JSON architecture): what a run directory stores."""
        tensors: dict[str, np.ndarray] = {
            "obs_mean": np.asarray(self.obs_mean, dtype=np.float64),
            "obs_std": np.asarray(self.obs_std, dtype=np.float64),
            "act_low": np.asarray(self.act_low, dtype=np.float64),
            "act_high": np.asarray(self.act_high, dtype=np.float64),
        }
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            tensors[f"layers.{i}.weight"] = np.asarray(w, dtype=np.float64)
            tensors[f"layers.{i}.bias"] = np.asarray(b, dtype=np.float64)
        return tensors, self.architecture()

    @staticmethod
    def shapes(arch: Any) -> dict[str, tuple[int, ...]] | None:
        """The name and shape of every tensor :meth:`to_state` writes for ``arch`` (None for
        an architecture that is not one: :meth:`from_state` says why)."""
        try:
            dims = [int(arch["obs_dim"]), *map(int, arch["hidden"]), int(arch["act_dim"])]
        except (KeyError, TypeError, ValueError):
            return None
        if len(dims) > 64 or not all(0 < d <= 1 << 20 for d in dims):
            return None
        out = {"obs_mean": (dims[0],), "obs_std": (dims[0],)}
        out |= {"act_low": (dims[-1],), "act_high": (dims[-1],)}
        for i in range(len(dims) - 1):
            out[f"layers.{i}.weight"] = (dims[i + 1], dims[i])
            out[f"layers.{i}.bias"] = (dims[i + 1],)
        return out

    @classmethod
    def from_state(cls, tensors: dict[str, Any], arch: dict[str, Any]) -> MLPPolicy:
        """Rebuild from :meth:`to_state` output; raises ``KeyError``/``ValueError`` if malformed."""
        n_layers = len(arch["hidden"]) + 1
        weights = [
            np.asarray(tensors[f"layers.{i}.weight"], dtype=np.float64) for i in range(n_layers)
        ]
        biases = [
            np.asarray(tensors[f"layers.{i}.bias"], dtype=np.float64) for i in range(n_layers)
        ]
        pol = cls(
            weights=weights,
            biases=biases,
            obs_mean=np.asarray(tensors["obs_mean"], dtype=np.float64),
            obs_std=np.asarray(tensors["obs_std"], dtype=np.float64),
            act_low=np.asarray(tensors["act_low"], dtype=np.float64),
            act_high=np.asarray(tensors["act_high"], dtype=np.float64),
            activation=str(arch.get("activation", "relu")),
            head=str(arch.get("head", "box")),
        )
        if pol.activation not in ACTIVATIONS:
            raise ValueError(f"unknown activation {pol.activation!r}")
        if pol.head not in HEADS or (pol.head == "heading" and pol.act_dim != 2):
            raise ValueError(f"unknown head {pol.head!r} for {pol.act_dim} actions")
        dims = [pol.obs_dim, *pol.hidden, pol.act_dim]
        if dims != [int(arch["obs_dim"]), *map(int, arch["hidden"]), int(arch["act_dim"])]:
            raise ValueError("layer shapes do not match the architecture")
        for i, (w, b) in enumerate(zip(weights, biases, strict=True)):
            if w.shape != (dims[i + 1], dims[i]) or b.shape != (dims[i + 1],):
                raise ValueError(
                    f"layer {i} has shape {w.shape}, expected {(dims[i + 1], dims[i])}"
                )
        if pol.obs_mean.shape != (dims[0],) or pol.obs_std.shape != (dims[0],):
            raise ValueError(f"obs_mean/obs_std do not have obs_dim = {dims[0]} entries")
        if pol.act_low.shape != (dims[-1],) or pol.act_high.shape != (dims[-1],):
            raise ValueError(f"act_low/act_high do not have act_dim = {dims[-1]} entries")
        return pol


def init_mlp(
    obs_dim: int,
    act_dim: int,
    hidden: list[int] | tuple[int, ...],
    act_low: np.ndarray,
    act_high: np.ndarray,
    rng: np.random.Generator,
    activation: str = "relu",
    zero_last: bool = False,
) -> MLPPolicy:
    """A freshly initialised policy (PyTorch's default uniform fan-in init)."""
    dims = [obs_dim, *hidden, act_dim]
    weights, biases = [], []
    for i in range(len(dims) - 1):
        bound = 1.0 / np.sqrt(dims[i])
        weights.append(rng.uniform(-bound, bound, size=(dims[i + 1], dims[i])))
        biases.append(rng.uniform(-bound, bound, size=dims[i + 1]))
    if zero_last:
        weights[-1][:] = 0.0
        biases[-1][:] = 0.0
    return MLPPolicy(
        weights=weights,
        biases=biases,
        obs_mean=np.zeros(obs_dim),
        obs_std=np.ones(obs_dim),
        act_low=np.asarray(act_low, dtype=np.float64),
        act_high=np.asarray(act_high, dtype=np.float64),
        activation=activation,
    )


def to_torch_module(policy: MLPPolicy):
    """An equivalent ``torch.nn.Module`` (float32) mapping obs -> action."""
    import torch

    class _TorchMLP(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.register_buffer("obs_mean", torch.as_tensor(policy.obs_mean, dtype=torch.float32))
            self.register_buffer("obs_std", torch.as_tensor(policy.obs_std, dtype=torch.float32))
            self.register_buffer("act_low", torch.as_tensor(policy.act_low, dtype=torch.float32))
            self.register_buffer("act_high", torch.as_tensor(policy.act_high, dtype=torch.float32))
            layers = []
            for w, b in zip(policy.weights, policy.biases, strict=True):
                lin = torch.nn.Linear(w.shape[1], w.shape[0])
                with torch.no_grad():
                    lin.weight.copy_(torch.as_tensor(w, dtype=torch.float32))
                    lin.bias.copy_(torch.as_tensor(b, dtype=torch.float32))
                layers.append(lin)
            self.layers = torch.nn.ModuleList(layers)
            self.relu = policy.activation == "relu"
            self.heading = policy.head == "heading"

        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            return self.body((obs - self.obs_mean) / self.obs_std)

        def body(self, x: torch.Tensor) -> torch.Tensor:
            """The action of already normalised observations ``(obs - obs_mean) / obs_std``
            (TD3 normalises a batch once for its actor and critics)."""
            n = len(self.layers)
            for i, layer in enumerate(self.layers):
                x = layer(x)
                if i < n - 1:
                    x = torch.relu(x) if self.relu else torch.tanh(x)
            if self.heading:  # :func:`heading`
                u = torch.tanh(x)
                r = torch.sqrt(u[:, 0] ** 2 + u[:, 1] ** 2)
                c = u * (1.0 / torch.clamp(r, min=1.0)).unsqueeze(1)
                s = torch.where(c[:, 0] < 0.0, -torch.ones_like(r), torch.ones_like(r))
                theta = torch.atan2(s * c[:, 1], s * c[:, 0])
                v = s * torch.clamp(r, max=1.0)
                return torch.stack([v, theta * (2.0 / 3.141592653589793)], 1)
            return self.act_low + (torch.tanh(x) + 1.0) * 0.5 * (self.act_high - self.act_low)

    return _TorchMLP()
