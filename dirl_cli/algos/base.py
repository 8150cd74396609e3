"""The learner seam: ``learn(task, cfg, rng, callback, episodes) -> LearnResult``.

A learner trains one edge policy on an :class:`~dirl_cli.envs.edge.EdgeTask`. It returns
a policy that maps a batch of observations (numpy, (n, obs_dim)) to actions (n, act_dim)
and can be saved as named arrays (safetensors), plus the env steps it used and a per-iteration
log. Learners never print or save: progress goes through ``callback``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np


class Policy(Protocol):
    """A deterministic edge policy."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Actions (n, act_dim) for observations (n, obs_dim)."""
        ...

    def to_state(self) -> tuple[dict[str, Any], dict[str, Any]]:
        """(named arrays for a safetensors file, JSON-able architecture) for the run directory."""
        ...


# callback(info) with info = {"iteration": i, "iterations": total, "env_steps": s, ...};
# returning False asks the learner to stop early.
LearnCallback = Callable[[dict[str, Any]], bool | None]


@dataclass
class LearnResult:
    policy: Policy
    env_steps: int  # every env step the learner simulated (selection rollouts included)
    log: list[dict[str, Any]] = field(default_factory=list)  # one JSON-able row per iteration
    state: dict[str, np.ndarray] | None = None
    """What a learner needs besides the policy to continue training (ARS: ``obs_stat``,
    its running observation statistics); None for a learner that cannot continue."""


DEFAULT_EPISODES = 30000
"""The default training budget (``train.episodes_per_edge``; the paper's k)."""


class Learner(Protocol):
    """A learner's ``learn`` function, as :data:`dirl_cli.algos.LEARNERS` returns it."""

    def __call__(
        self,
        task: Any,
        cfg: Any,
        rng: np.random.Generator,
        callback: LearnCallback | None = None,
        episodes: int = DEFAULT_EPISODES,
    ) -> LearnResult: ...
