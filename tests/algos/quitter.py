"""A toy learner for the learner seam's tests: it gives up after a few iterations of
``lockstep`` episodes each, with a constant policy. No ``directions``: its settings say what
an iteration spends (``episodes_per_iteration``), as every learner's do."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

import numpy as np

from dirl_cli.algos.base import LearnResult
from dirl_cli.algos.nets import MLPPolicy
from dirl_cli.core.registry import LearnerEntry
from dirl_cli.files.dataclass_yaml import Range


@dataclass
class QuitterConfig:
    lockstep: Annotated[int, Range(1, 100)] = 10
    """Episodes per iteration."""
    patience: Annotated[int, Range(1, 100)] = 3
    """Iterations before it gives up."""

    def episodes_per_iteration(self) -> int:
        return self.lockstep


def learn(task, cfg: QuitterConfig, rng, callback=None, episodes: int = 1000) -> LearnResult:
    d, a = task.sim.obs_dim, task.sim.act_dim
    policy = MLPPolicy(
        [np.zeros((a, d))], [rng.uniform(-1, 1, size=a)], np.zeros(d), np.ones(d),
        task.sim.act_low, task.sim.act_high, "tanh",
    )  # fmt: skip
    iterations = max(1, episodes // cfg.lockstep)
    log = [{"iteration": i + 1, "iterations": iterations, "env_steps": 0, "success_rate": 0.0}
           for i in range(min(cfg.patience, iterations))]  # fmt: skip
    if cfg.patience < iterations:
        log[-1]["gave_up"] = True
    return LearnResult(policy=policy, env_steps=0, log=log)


ENTRY = LearnerEntry(
    "tests.algos.quitter:learn",
    "tests.algos.quitter:QuitterConfig",
    "gives up",
    policy="dirl_cli.algos.nets:MLPPolicy",
)
