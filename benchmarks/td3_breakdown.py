"""Where a TD3 gradient step's time goes, for a git revision's ``td3.py`` and this tree's.

Each version trains the first Fetch edge (``benchmarks/fetch_td3.py``) for ``--episodes``
episodes (torch on one thread) under ``torch.profiler``, and the self time of every torch
operator is summed into parts, printed as shares of all operators' time (the actor's
forward pass during collection included, a small part):

* products: the matrix products (``mm``, ``bmm``, ``addmm``, ``baddbmm``, oneDNN's linear);
* fills: ``fill_`` (autograd's seed gradients and zeroed buffers; the written-out step's
  constant gradient of the actor's loss);
* Adam: ``_fused_adam_``, the optimiser's step counts (``_foreach_add_``) and zero_grad;
* target update: ``lerp_`` and ``_foreach_lerp_``;
* replay: sampling (``randint``, ``index_select``) and adding rows (``index_put_``);
* elementwise and the rest: every other operator (casts and copies, ReLU and its
  backward, sums, the loss, concatenation, normalisation).

The update's CPU time per gradient step (the learner's ``train_s``) is printed beside it.
The profiler's times are wall times of each operator: on a loaded machine they include
time the process waited, so read the parts as shares.

    python benchmarks/td3_breakdown.py --baseline 6b43737 --episodes 40
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import sys
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from td3_speed import load_revision
from td3_step import train

PARTS = {
    "products": ("aten::mm", "aten::bmm", "aten::addmm", "aten::baddbmm",
                 "mkldnn::_linear_pointwise"),
    "Adam": ("aten::_fused_adam_", "aten::_foreach_add_", "Optimizer.zero_grad#Adam.zero_grad"),
    "target update": ("aten::lerp_", "aten::_foreach_lerp_"),
    "replay": ("aten::randint", "aten::index_select", "aten::index_put_",
               "aten::_index_put_impl_"),
    "fills": ("aten::fill_",),
}  # fmt: skip


def breakdown(module, episodes: int, seed: int, **cfg) -> tuple[dict[str, float], float]:
    """({part: operators' self time in ms}, the update's CPU ms per gradient step)."""
    from torch.profiler import ProfilerActivity, profile

    train(module, 30, seed, **cfg)  # warm
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        per_step, _ = train(module, episodes, seed, **cfg)
    parts: dict[str, float] = defaultdict(float)
    for ev in prof.key_averages():
        name = ev.key
        if name.startswith(("Optimizer.step", "ProfilerStep")):
            continue  # parents of the operators counted
        part = next((p for p, names in PARTS.items() if name in names), "elementwise and rest")
        parts[part] += ev.self_cpu_time_total / 1e3  # ms
    return parts, per_step * 1e3


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="6b43737", help="git revision to compare against")
    ap.add_argument("--episodes", type=int, default=40, help="episodes (40 steps each)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    import torch

    torch.set_num_threads(1)
    from dirl_cli.algos import td3 as current

    versions = {args.baseline: (load_revision(args.baseline), {}), "tree": (current, {}),
                "tree, bf16": (current, {"bf16": True})}  # fmt: skip
    for name, (module, extra) in versions.items():
        parts, step_ms = breakdown(module, args.episodes, args.seed, **extra)
        total = sum(parts.values())
        print(f"{name}: {step_ms:.2f} ms CPU per gradient step; operators' self time by part:")
        for part, ms in sorted(parts.items(), key=lambda kv: -kv[1]):
            print(f"  {part:22s} {100 * ms / total:5.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
