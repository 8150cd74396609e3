"""Numpy pieces of small networks trained by hand: flat parameter vectors, ReLU MLP stacks
with their backward pass, Adam, a replay buffer and a generator's state as an array.

Used by the numpy TD3 agent (:mod:`dirl_cli.algos.td3_agent`) and HRM's DQN controller
(:mod:`dirl_cli.algos.hrm_dqn`). Every network's parameters live in ONE flat float32
vector (each layer's weight and bias are views into it), so Adam, a soft target update and
a gradient reset are a few whole-vector operations. Weights are (out, in) as in torch; a
*stack* of k MLPs (k = 2: TD3's twin critics) has layer i as a (k, out, in) weight and a
(k, out) bias, so each layer of the stack is one batched matrix product.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

F32 = np.float32
BETA1, BETA2, EPS = 0.9, 0.999, 1e-8  # torch.optim.Adam's defaults


# ---------------------------------------------------------------------------------------
# Flat parameter vectors


def layer_views(flat: np.ndarray, dims: list[int], stack: int = 0):
    """[(W, b)] views into ``flat`` for an MLP with layer sizes ``dims``: W (out, in) and b
    (out,), or with ``stack`` > 0 W (stack, out, in) and b (stack, out)."""
    views, at, lead = [], 0, (stack,) if stack else ()
    for d_in, d_out in itertools.pairwise(dims):
        k = stack or 1
        n_w, n_b = k * d_out * d_in, k * d_out
        w = flat[at : at + n_w].reshape(*lead, d_out, d_in)
        b = flat[at + n_w : at + n_w + n_b].reshape(*lead, d_out)
        views.append((w, b))
        at += n_w + n_b
    if at != flat.size:
        raise ValueError(f"a flat vector of {flat.size} values for {at} parameters")
    return views


def n_params(dims: list[int], stack: int = 0) -> int:
    k = stack or 1
    return sum(k * (i * o + o) for i, o in itertools.pairwise(dims))


class Adam:
    """torch.optim.Adam (no weight decay, no amsgrad) on one flat float32 vector."""

    def __init__(self, params: np.ndarray, lr: float):
        self.params, self.lr, self.steps = params, lr, 0
        self.m, self.v = np.zeros_like(params), np.zeros_like(params)
        self._tmp = np.empty_like(params)

    def step(self, grad: np.ndarray) -> None:
        self.steps += 1
        m, v, tmp = self.m, self.v, self._tmp
        m *= F32(BETA1)  # m <- b1 m + (1 - b1) g
        np.multiply(grad, F32(1.0 - BETA1), out=tmp)
        m += tmp
        v *= F32(BETA2)  # v <- b2 v + (1 - b2) g^2
        np.multiply(grad, grad, out=tmp)
        tmp *= F32(1.0 - BETA2)
        v += tmp
        bc1, bc2 = 1.0 - BETA1**self.steps, 1.0 - BETA2**self.steps
        np.sqrt(v, out=tmp)  # p <- p - lr / bc1 * m / (sqrt(v) / sqrt(bc2) + eps)
        tmp /= F32(np.sqrt(bc2))
        tmp += F32(EPS)
        np.divide(m, tmp, out=tmp)
        tmp *= F32(-self.lr / bc1)
        self.params += tmp


def stack_forward(layers, x: np.ndarray, keep: list | None = None) -> np.ndarray:
    """Outputs (stack, batch, out) of a stack of ReLU MLPs with a linear last layer, for
    float32 inputs ``x`` (batch, in) shared by the stack; ``keep`` collects each layer's
    input (the first is ``x`` itself). ``layers``: :func:`layer_views` with ``stack``."""
    h = x
    last = len(layers) - 1
    for i, (w, b) in enumerate(layers):
        if keep is not None:
            keep.append(h)
        h = np.matmul(h, w.transpose(0, 2, 1))  # (stack, batch, out)
        h += b[:, None, :]
        if i < last:
            np.maximum(h, F32(0.0), out=h)
    return h


def stack_backward(layers, grads, keep: list, g: np.ndarray, ones: np.ndarray) -> None:
    """Backward pass of :func:`stack_forward`: from ``g`` = d loss / d output (stack, batch,
    out) and the inputs ``keep`` it recorded, write each layer's weight and bias gradient
    into the views ``grads`` (``ones``: a (1, batch) row of ones)."""
    for i in range(len(layers) - 1, -1, -1):
        (w, _), (gw, gb), h = layers[i], grads[i], keep[i]
        np.matmul(g.transpose(0, 2, 1), h, out=gw)
        np.matmul(ones, g, out=gb[:, None, :])  # the bias gradient: a sum over the batch
        if i:
            g = np.matmul(g, w)
            g *= h > 0


# ---------------------------------------------------------------------------------------
# Replay buffer


class ReplayBuffer:
    """A ring buffer of (obs, action, reward, next_obs, terminal) rows in one float32 array,
    so a sample is one gather (the numpy twin of ``algos.td3.ReplayBuffer``)."""

    def __init__(self, capacity: int, obs_dim: int, act_dim: int):
        self.capacity, self.ptr, self.size = capacity, 0, 0
        self.sizes = (obs_dim, act_dim, 1, obs_dim, 1)
        self.data = np.zeros((capacity, sum(self.sizes)), dtype=F32)
        self.cuts = np.cumsum(self.sizes)[:-1].tolist()

    def add(self, obs, act, rew, next_obs, term) -> None:
        n = len(obs)
        cols = (obs, act, rew, next_obs, term)
        if self.ptr + n <= self.capacity:  # the usual case: rows written in place
            rows = self.data[self.ptr : self.ptr + n]
            for x, lo, hi in zip(cols, [0, *self.cuts], [*self.cuts, rows.shape[1]], strict=True):
                rows[:, lo:hi] = np.asarray(x).reshape(n, hi - lo)
            self.ptr = (self.ptr + n) % self.capacity
            self.size = min(self.size + n, self.capacity)
            return
        rows = np.concatenate([np.asarray(x, dtype=F32).reshape(n, -1) for x in cols], axis=1)
        for i0 in range(0, n, self.capacity):  # wrapping, or batches larger than the buffer
            chunk = rows[i0 : i0 + self.capacity]
            k = len(chunk)
            idx = (self.ptr + np.arange(k)) % self.capacity
            self.data[idx] = chunk
            self.ptr = (self.ptr + k) % self.capacity
            self.size = min(self.size + k, self.capacity)

    def sample(self, batch_size: int, gen: np.random.Generator) -> list[np.ndarray]:
        """(obs, act, rew, next_obs, term) of ``batch_size`` rows drawn with replacement."""
        idx = gen.integers(0, self.size, batch_size)
        obs, act, rew, next_obs, term = np.split(self.data.take(idx, axis=0), self.cuts, axis=1)
        return [obs, act, rew[:, 0], next_obs, term[:, 0]]


# ---------------------------------------------------------------------------------------
# Generator state


def pcg64_to_array(gen: np.random.Generator) -> np.ndarray:
    """A PCG64 generator's state as six uint64 (its 128-bit state and increment, halves)."""
    st = gen.bit_generator.state
    s, inc = st["state"]["state"], st["state"]["inc"]
    mask = (1 << 64) - 1
    return np.array(
        [s >> 64, s & mask, inc >> 64, inc & mask, st["has_uint32"], st["uinteger"]],
        dtype=np.uint64,
    )


def array_to_pcg64(gen: np.random.Generator, a: np.ndarray) -> None:
    v = [int(x) for x in a]
    gen.bit_generator.state = {
        "bit_generator": "PCG64",
        "state": {"state": (v[0] << 64) | v[1], "inc": (v[2] << 64) | v[3]},
        "has_uint32": v[4],
        "uinteger": v[5],
    }


def fitted(
    state: dict[str, Any], key: str, like: np.ndarray, n_rows: int | None = None
) -> np.ndarray:
    """``state[key]`` as an array of ``like``'s dtype and shape (with ``n_rows`` rows, when
    given); ValueError naming the key when it does not fit, KeyError when it is missing."""
    a = np.asarray(state[key])
    shape = like.shape if n_rows is None else (n_rows, *like.shape[1:])
    if a.shape != shape or a.dtype != like.dtype:
        raise ValueError(f"`{key}` is {a.dtype}{list(a.shape)}, expected {like.dtype}{list(shape)}")
    return a
