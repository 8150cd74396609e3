"""TLTL (Li, Vasile, Belta, IROS 2017): one stateless policy, trained by ARS to maximise
the robustness of the spec over its whole rollout (:mod:`dirl_cli.methods.tltl_robustness`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from dirl_cli.algos.rollout_ars import RolloutARSConfig
from dirl_cli.methods.rollout_method import RolloutMethod
from dirl_cli.methods.tltl_robustness import trajectory_robustness
from dirl_cli.predicates.bind import compile_pred
from dirl_cli.spec.ast import Spec
from dirl_cli.task.method_config import TltlConfig

SCORE_BOUND = 1e6
"""Robustness is clipped to +-this (``true``/``false`` predicates are +-inf)."""


def default_config() -> RolloutARSConfig:
    """The reference code's TLTL ARS settings for 9 rooms: ``train.tltl``'s defaults, 1000
    iterations."""
    return replace(TltlConfig().resolved(("rooms9", "")), iterations=1000)


class Tltl(RolloutMethod):
    """TLTL as a method (``--method tltl``): one stateless policy, exportable as a plain MLP."""

    name = "tltl"
    config_cls = TltlConfig

    def product_task(self, cfg: TltlConfig, bound: Any, horizon: int) -> TltlTask:
        return TltlTask(bound.task.spec, bound.fns, bound.sim, horizon)


@dataclass
class TltlTask:
    """Rollouts of a Markov policy scored by their robustness (a :class:`~dirl_cli.algos.rollout_ars.ProductTask`)."""

    spec: Spec
    fns: dict
    sim: Any
    horizon: int

    def __post_init__(self) -> None:
        self.in_dim = self.sim.obs_dim
        self.extra_dim = 0
        self.heads = 1
        self._pred_cache: dict = {}

    def pred_fn(self, pred):
        if pred not in self._pred_cache:
            self._pred_cache[pred] = compile_pred(pred, self.fns)
        return self._pred_cache[pred]

    def tracker(self, n: int) -> _TrajectoryTracker:
        return _TrajectoryTracker(self, n)


class _TrajectoryTracker:
    def __init__(self, task: TltlTask, n: int):
        self.task, self.n = task, n
        self.seen: list[np.ndarray] = []

    def inputs(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return obs, np.zeros(len(obs), dtype=np.int64)

    def observe(self, obs: np.ndarray, extra: np.ndarray) -> None:
        self.seen.append(np.array(obs, dtype=np.float64))

    def returns(self) -> np.ndarray:
        traj = np.stack(self.seen, axis=1)  # (n, L, d)
        r = trajectory_robustness(self.task.spec, self.task.pred_fn, traj)
        return np.clip(r, -SCORE_BOUND, SCORE_BOUND)
