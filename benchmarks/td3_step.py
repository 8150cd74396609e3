"""One TD3 gradient step against its FLOP bound, and a git revision's step against this tree's.

The Fetch shapes: 31 observations, 4 actions, the paper's TD3 (2 x 256 actor and twin
critics, batch 256, actor every second step). Torch on one thread (``OMP_NUM_THREADS=1``
is set before torch loads), every time CPU time of this process.

1. FLOPs of one gradient step, counted from the layer sizes: the target actor and both
   target critics forward, both critics forward and backward (weight gradients of every
   layer, input gradients of all but the first), and every ``policy_delay`` steps the
   actor forward, Q1 forward, Q1's input gradients and the actor's backward; Adam and the
   soft target update as 10 and 3 FLOPs per weight.
2. The bound: those matrix products alone, once with torch's CPU BLAS (``torch.mm``/
   ``torch.bmm``, MKL in the PyPI wheels) and once with oneDNN (``mkldnn._linear_pointwise``)
   on random tensors of the same sizes (what this core's matmul achieves at these sizes;
   the faster of the two is the float32 bound), once in bfloat16 (``torch.mm``/``torch.bmm``
   of bfloat16 tensors: the bound of ``bf16: true``), and one 1024 x 1024 product with each
   for reference.
3. The step itself: each round trains the first Fetch edge (``benchmarks/fetch_td3.py``)
   for ``--episodes`` episodes with ``dirl_cli/algos/td3.py`` as it is at ``--baseline``,
   with this tree's, and with this tree's at ``bf16: true``, interleaved, and reads the
   learner's update time (``train_s``, CPU) per gradient step.

    python benchmarks/td3_step.py --baseline 6b43737 --rounds 5 --episodes 60
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import itertools
import statistics
import sys
import time
import types
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from td3_speed import load_revision


def layer_dims(obs_dim: int, act_dim: int, hidden: tuple[int, ...]):
    return [obs_dim, *hidden, act_dim], [obs_dim + act_dim, *hidden, 1]


def products(obs_dim: int, act_dim: int, hidden: tuple[int, ...], batch: int, delay: int):
    """[(twins, m, k, n, weight)] of one gradient step: ``twins`` products of (m, k) x (k, n),
    ``weight`` of them per step (1 / delay for the actor's)."""
    a, c = layer_dims(obs_dim, act_dim, hidden)
    la, lc = list(itertools.pairwise(a)), list(itertools.pairwise(c))
    out = [(1, batch, i, o, 1.0) for i, o in la]  # target actor
    out += [(2, batch, i, o, 1.0) for i, o in lc] * 2  # target critics, critics forward
    out += [(2, i, batch, o, 1.0) for i, o in lc]  # critics' weight gradients
    out += [(2, batch, o, i, 1.0) for i, o in lc[1:]]  # critics' input gradients
    w = 1.0 / delay
    out += [(1, batch, i, o, w) for i, o in la]  # actor forward
    out += [(1, batch, i, o, w) for i, o in lc]  # Q1 forward
    out += [(1, batch, o, i, w) for i, o in lc]  # Q1 input gradients (to the action)
    out += [(1, i, batch, o, w) for i, o in la]  # actor weight gradients
    out += [(1, batch, o, i, w) for i, o in la[1:]]  # actor input gradients
    return out


def flops(obs_dim, act_dim, hidden, batch, delay) -> tuple[float, float]:
    """(matmul FLOPs, Adam + target-update FLOPs) of one gradient step."""
    mm = sum(
        2.0 * t * m * k * n * w
        for t, m, k, n, w in products(obs_dim, act_dim, hidden, batch, delay)
    )
    a, c = layer_dims(obs_dim, act_dim, hidden)
    n_actor = sum(i * o + o for i, o in itertools.pairwise(a))
    n_critic = 2 * sum(i * o + o for i, o in itertools.pairwise(c))
    other = 10.0 * n_critic + (10.0 * n_actor + 3.0 * (n_actor + n_critic)) / delay
    return mm, other


def cpu_median(f, reps: int, rounds: int = 7) -> float:
    f()
    times = []
    for _ in range(rounds):
        t0 = time.process_time()
        for _ in range(reps):
            f()
        times.append((time.process_time() - t0) / reps)
    return statistics.median(times)


def matmul_bound(obs_dim, act_dim, hidden, batch, delay, lib: str) -> tuple[float, float]:
    """(seconds of one step's matrix products alone, GFLOP/s of a 1024 x 1024 product), with
    torch's BLAS (``torch.mm``/``torch.bmm``, lib "blas"), oneDNN
    (``mkldnn._linear_pointwise``, "onednn") or ``torch.mm``/``torch.bmm`` in bfloat16
    ("bf16")."""
    import torch

    dtype = torch.bfloat16 if lib == "bf16" else torch.float32
    if lib == "onednn":
        lp = torch.ops.mkldnn._linear_pointwise

        def mm(x, y):  # x @ y, y given as (n, k)
            return lp(x, y, None, "none", [], "")

        def bmm(x, y):
            return [mm(x[0], y[0]), mm(x[1], y[1])]

        def mat(k, n):
            return torch.randn(n, k)
    else:
        mm, bmm = torch.mm, torch.bmm

        def mat(k, n):
            return torch.randn(k, n, dtype=dtype)

    actor_every = round(delay)
    ops = []
    for t, m, k, n, w in products(obs_dim, act_dim, hidden, batch, delay):
        if t == 2:
            x, y = torch.randn(2, m, k, dtype=dtype), torch.stack([mat(k, n), mat(k, n)])
            ops.append((bmm, x, y, w))
        else:
            ops.append((mm, torch.randn(m, k, dtype=dtype), mat(k, n), w))

    def step_pair():  # `delay` steps' products: the actor's once
        for _ in range(actor_every):
            for f, x, y, w in ops:
                if w == 1.0:
                    f(x, y)
        for f, x, y, w in ops:
            if w != 1.0:
                f(x, y)

    t_step = cpu_median(step_pair, 20) / actor_every
    big = torch.randn(1024, 1024, dtype=dtype)
    t_big = cpu_median(lambda: mm(big, big), 5)
    return t_step, 2.0 * 1024**3 / t_big / 1e9


def train(module, episodes: int, seed: int, **cfg):
    """(CPU s per gradient step of the updates, the trained policy)."""
    from fetch_td3 import first_edge

    from dirl_cli.envs.defs import FetchEnvDef
    from dirl_cli.envs.fetch import FetchSim

    module.time = types.SimpleNamespace(perf_counter=time.process_time)  # its only use of time
    envdef = FetchEnvDef()
    rng = np.random.default_rng(seed)
    task = first_edge(FetchSim(envdef), envdef, rng)
    res = module.learn(task, module.TD3Config(**cfg), rng, episodes=episodes)
    last = res.log[-1]
    return last["train_s"] / last["gradient_steps"], res.policy


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="6b43737", help="git revision to compare against")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--episodes", type=int, default=60, help="episodes per run (40 steps each)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-bf16", action="store_true", help="leave out the tree with bf16: true")
    args = ap.parse_args()

    import torch

    torch.set_num_threads(1)
    from dirl_cli.algos import td3 as current
    from dirl_cli.envs.fetch import ACT_DIM, OBS_DIM

    cfg = current.TD3Config()
    shape = (OBS_DIM, ACT_DIM, tuple(cfg.hidden), cfg.batch_size, cfg.policy_delay)
    mm, other = flops(*shape)
    print(f"one gradient step: {mm / 1e6:.0f} MFLOP in matrix products, {other / 1e6:.1f} MFLOP "
          f"in Adam and the target update")  # fmt: skip
    bound = {}
    for lib, name in (("blas", "torch's BLAS"), ("onednn", "oneDNN"), ("bf16", "bfloat16")):
        t_mm, peak = bound[lib] = matmul_bound(*shape, lib=lib)
        print(f"its products alone, {name}: {t_mm * 1e3:.2f} ms CPU ({mm / t_mm / 1e9:.0f} GFLOP/s); "
              f"a 1024 x 1024 product: {peak:.0f} GFLOP/s")  # fmt: skip
    f32 = min(bound["blas"][0], bound["onednn"][0])  # the faster library's float32 products

    versions = {args.baseline: (load_revision(args.baseline), {}, f32), "tree": (current, {}, f32)}
    if not args.no_bf16:
        versions["tree, bf16"] = (current, {"bf16": True}, bound["bf16"][0])
    per_step: dict[str, list[float]] = {name: [] for name in versions}
    for r in range(args.rounds):
        for name, (module, extra, t_mm) in versions.items():
            s, _ = train(module, args.episodes, args.seed + r, **extra)
            per_step[name].append(s)
            print(f"round {r}  {name:12s} {s * 1e3:6.2f} ms CPU per gradient step "
                  f"({s / t_mm:.2f} x its products' bound)", flush=True)  # fmt: skip
    base = statistics.median(per_step[args.baseline])
    for name, xs in per_step.items():
        med, t_mm = statistics.median(xs), versions[name][2]
        print(f"{name:12s} median {med * 1e3:6.2f} ms/step  {base / med:.2f} x the baseline's speed, "
              f"{med / t_mm:.2f} x its products' bound, {mm / med / 1e9:.0f} GFLOP/s")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
