"""The stopping rules a value learner shares with ARS (:mod:`dirl_cli.algos.ars`): an
early-stop check of its current policy, the checked policy that came nearest to passing,
a stall over checks and the give-up rule. DQN and TD3 (with ``stop_success``) call
:meth:`CheckedStops.after_iteration` once per iteration.

A value learner's greedy policy swings between good and worse as its values move, so it
returns the checked policy that came nearest to passing (measured: docs/benchmarks.md, "A
value learner for Discrete worlds")."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from dirl_cli.algos.ars import check_rollouts, hopeless
from dirl_cli.envs.edge import EdgeTask, EdgeVecEnv

CHECKS_PER_EPISODE = 3
"""Check rollouts a learner may spend per episode of its budget: with the budget's own
episodes, at most 4 x the budget's episodes in all, the edge store's bound on a record's
env steps (:data:`dirl_cli.store.records.TRAIN_STEPS_FACTOR`)."""


class CheckedStops:
    """The rules over settings with ``stop_success``, ``check_every``, ``check_trigger``,
    ``check_episodes``, ``stall_checks``, ``giveup_window`` and ``giveup_gain``, for a
    learner on a budget of ``episodes``."""

    def __init__(self, task: EdgeTask, cfg: Any, episodes: int):
        self.task, self.cfg = task, cfg
        # a check that could take the checks past CHECKS_PER_EPISODE x the budget is skipped
        self.allowed = CHECKS_PER_EPISODE * max(0, int(episodes))
        self.checked = 0  # check rollouts so far
        self.need = int(np.ceil((cfg.stop_success or 0.0) * cfg.check_episodes - 1e-9))
        self.closest: list[float] = []  # per iteration, for the give-up rule
        self.succeeded = False
        self.wins = -1  # the best check's successes
        self.policy: Any = None  # its policy (the later one at a tie)
        self.stalled = 0  # checks in a row that came no nearer

    def after_iteration(
        self,
        row: dict[str, Any],
        env: EdgeVecEnv,
        it: int,
        ready: bool,
        policy: Callable[[], Any],
        rng: np.random.Generator,
        check_env: Callable[[], EdgeVecEnv],
    ) -> bool:
        """Whether to stop after iteration ``it`` (its episodes just ended in ``env``),
        marking ``row`` (``gave_up``, ``check_success``/``check_episodes``, ``plateaued``).
        ``ready``: the learner may be checked (its warm-up is over); ``policy()``: its
        current policy; ``check_env()``: the env a check rolls out in."""
        cfg = self.cfg
        self.closest.append(float(env.progress.max()))
        self.succeeded = self.succeeded or bool(env.success.any())
        if hopeless(self.closest, self.succeeded, cfg):
            row["gave_up"] = True
            return True
        if (
            cfg.stop_success is None
            or not ready
            or it % cfg.check_every != 0
            or row["success_rate"] < cfg.check_trigger
            or self.checked + cfg.check_episodes > self.allowed
        ):
            return False
        pol = policy()
        wins, tried = check_rollouts(
            self.task, pol, cfg.check_episodes, rng, check_env(), self.need
        )
        self.checked += tried
        row["check_success"], row["check_episodes"] = wins / tried, tried
        self.stalled = 0 if wins > self.wins else self.stalled + 1
        if wins >= self.wins:
            self.wins, self.policy = wins, pol
        if tried >= cfg.check_episodes and wins >= self.need:
            return True
        if cfg.stall_checks is not None and self.stalled >= cfg.stall_checks:
            row["plateaued"] = True
            return True
        return False

    def result(self, policy: Callable[[], Any]) -> Any:
        """The checked policy that came nearest to passing, or ``policy()`` when none was."""
        return self.policy if self.policy is not None else policy()
