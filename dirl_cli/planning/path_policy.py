"""The path policy pi_rho (paper, Section 4.2): run each edge's policy until the edge's
target holds, then switch to the next. Stateful: each rollout keeps its stage index.

Batched: ``stage`` is an int array over rollouts. An edge out of the initial vertex may be
achieved at once (its target already holds); every later edge needs at least one step.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dirl_cli.algos.base import Policy
from dirl_cli.predicates import QuantFn


class PathPolicy:
    def __init__(self, policies: Sequence[Policy], targets: Sequence[QuantFn], act_dim: int):
        if len(policies) != len(targets):
            raise ValueError("one target per edge policy")
        self.policies = list(policies)
        self.targets = list(targets)
        self.act_dim = act_dim

    @property
    def stages(self) -> int:
        return len(self.policies)

    def start(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Fresh (stage, steps taken in the stage) for ``n`` rollouts."""
        return np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)

    def advance(self, obs: np.ndarray, stage: np.ndarray, in_stage: np.ndarray) -> None:
        """Move rollouts whose current target holds to the next stage (in place)."""
        for _ in range(self.stages):
            moved = False
            for j, target in enumerate(self.targets):
                sel = (stage == j) & ((in_stage > 0) | (j == 0))
                if not sel.any():
                    continue
                hit = np.zeros(len(obs), dtype=bool)
                hit[sel] = target(obs[sel]) > 0
                if hit.any():
                    stage[hit] = j + 1
                    in_stage[hit] = 0
                    moved = True
            if not moved:
                break

    def act(self, obs: np.ndarray, stage: np.ndarray) -> np.ndarray:
        """Actions of each rollout's current edge policy (zeros once the path is complete)."""
        actions = np.zeros((len(obs), self.act_dim))
        for j, pol in enumerate(self.policies):
            sel = stage == j
            if sel.any():
                actions[sel] = pol.act(obs[sel])
        return actions
