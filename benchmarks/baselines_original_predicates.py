"""Ablation: SPECTRL / TLTL trained on the original code's rooms predicate values.

The house's ``reach`` is the L-inf margin inside the box and minus the L1 distance outside
(dirl_cli/predicates/rooms.py); the original's is the L-inf margin everywhere (minus the
L-inf distance outside). Both are positive exactly inside the open box, so success (judged
with the house's predicates) means the same; only the training reward differs.

    python benchmarks/baselines_original_predicates.py specs/rooms9/phi5.yaml spectrl 0 OUT
"""

from __future__ import annotations

import sys

import numpy as np

from dirl_cli.config import load_task
from dirl_cli.methods.baselines import train_baseline
from dirl_cli.predicates.rooms import CentreBoxValue
from dirl_cli.train import bind_task


class LinfBoxValue:
    """sign * min(m_0, m_1): the original's margin, inside and outside the box."""

    def __init__(self, box: CentreBoxValue):
        self.box = box

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        b = self.box
        s0, s1 = obs[..., 0], obs[..., 1]
        m0 = np.minimum(s0 - b.low0, b.high0 - s0)
        m1 = np.minimum(s1 - b.low1, b.high1 - s1)
        return b.sign * np.minimum(m0, m1)


def main(task_path: str, method: str, seed: str, out: str) -> None:
    bound = bind_task(load_task(task_path))
    fns = {a: LinfBoxValue(f) if isinstance(f, CentreBoxValue) else f for a, f in bound.fns.items()}
    s = train_baseline(task_path, method, int(seed), out=out, train_fns=fns)
    print({k: s[k] for k in ("method", "seed", "env_steps", "final")})


if __name__ == "__main__":
    main(*sys.argv[1:5])
