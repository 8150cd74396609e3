"""The learner seam: ``learn(task, cfg, rng, callback, episodes) -> LearnResult``.

A learner trains one edge policy on an :class:`~dirl_cli.envs.edge.EdgeTask`. It returns
a policy that maps a batch of observations (numpy, (n, obs_dim)) to actions (n, act_dim)
and can be saved as named arrays (safetensors), plus the env steps it used and a per-iteration
log. Learners never print or save: progress goes through ``callback``.

What the runtime relies on is declared here: the policy class a learner returns (its
``registry.LEARNERS`` entry's ``policy``, rebuilt from a run with ``from_state``), the
training episodes one iteration (one log row) spends (:class:`IterationUnit`, which every
learner's settings implement: the budget a retry may still spend), and which rule stopped
it (:class:`StopRule`, a log row's ``gave_up``/``plateaued``/``check_success``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Protocol, runtime_checkable

import numpy as np


class Policy(Protocol):
    """A deterministic edge policy."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Actions (n, act_dim) for observations (n, obs_dim)."""
        ...

    def to_state(self) -> tuple[dict[str, Any], dict[str, Any]]:
        """(named arrays for a safetensors file, JSON-able architecture) for the run directory."""
        ...


@runtime_checkable
class IterationUnit(Protocol):
    """A learner's settings say how many training episodes one iteration (one log row)
    spends, so an edge's budget can be split across retries whatever its learner."""

    def episodes_per_iteration(self) -> int:
        """Training episodes per iteration (ARS: 2 x directions; TD3: its lockstep episodes)."""
        ...


class StopRule(str, Enum):
    """Which rule ended a learner's run on an edge. Each value is the opening words of the
    reason as printed and recorded (``EdgeRecord.stop``)."""

    NO_ITERATIONS = "no iterations"
    GAVE_UP = "gave up"
    PLATEAU = "plateau"
    PASSED_CHECK = "passed the check"
    BUDGET = "used its budget"
    NOT_TRAINED = "not trained"

    @classmethod
    def of_words(cls, text: str) -> StopRule | None:
        """The rule of a reason recorded in words only (an edge-store record, a run written
        before ``stop_rule`` was recorded): the rule its words open with; None for none."""
        return next((r for r in cls if text.startswith(r.value)), None)

    @classmethod
    def of_record(cls, rec: Any) -> StopRule | None:
        """The rule that stopped the learner of an edge record: its ``stop_rule``, else (a
        run written before the rule was recorded) the rule its ``stop`` words open with;
        None for a rule this dirl does not know."""
        if rec.stop_rule:
            return next((r for r in cls if r.value == rec.stop_rule), None)
        return cls.of_words(rec.stop)


@dataclass(frozen=True)
class StopReason:
    """Which rule stopped a learner (:attr:`rule`) and the sentence saying so (:attr:`text`)."""

    rule: StopRule
    text: str

    def __str__(self) -> str:
        return self.text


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
