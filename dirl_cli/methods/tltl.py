"""TLTL (Li, Vasile, Belta, IROS 2017): one stateless policy, trained by ARS to maximise
the robustness of the spec over its whole rollout (:mod:`dirl_cli.methods.tltl_robustness`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Annotated, Any

import numpy as np

from dirl_cli.dataclass_yaml import Len, Range
from dirl_cli.limits import MAX_DIRECTIONS, MAX_WIDTH
from dirl_cli.methods.rollout_ars import RolloutARSConfig
from dirl_cli.methods.rollout_method import RolloutMethod, RolloutMethodConfig
from dirl_cli.methods.tltl_robustness import trajectory_robustness
from dirl_cli.predicates.bind import compile_pred
from dirl_cli.spec.ast import Spec

SCORE_BOUND = 1e6
"""Robustness is clipped to +-this (``true``/``false`` predicates are +-inf)."""


def default_config() -> RolloutARSConfig:
    """The reference's TLTL ARS settings for 9 rooms (BASELINES.md section 2). Deviation: the
    reference takes sigma_R over all 2N returns; here over the top b's, as ARS V2-t."""
    return RolloutARSConfig(directions=30, top=10, noise=0.04, step_size=0.3, hidden=(50, 50))


# the reference's ARS exploration noise nu and step size alpha per world (BASELINES.md section 2)
PAPER_NOISE_STEP: dict[str, tuple[float, float]] = {
    "rooms9": (0.04, 0.3),
    "rooms16-open": (0.03, 0.4),
    "rooms16-blocked": (0.03, 0.4),
}


@dataclass
class TltlConfig(RolloutMethodConfig):
    """``train.tltl``: the reference's settings (2 x 50 ReLU, N 30, b 10; nu 0.04 and
    alpha 0.3 on 9 rooms, 0.03 and 0.4 on 16 rooms) as defaults."""

    top: Annotated[int, Range(1, MAX_DIRECTIONS)] = 10
    noise: Annotated[float, Range(0, 1e6, open_lo=True)] | None = None
    """nu; None: the reference's for the world (0.04 on 9 rooms, 0.03 on 16 rooms), else 0.04."""
    step_size: Annotated[float, Range(0, 1e6, open_lo=True)] | None = None
    """alpha; None: the reference's for the world (0.3 on 9 rooms, 0.4 on 16 rooms), else 0.3."""
    hidden: Annotated[tuple[Annotated[int, Range(1, MAX_WIDTH)], ...], Len(1, 16)] = (50, 50)

    def resolved(self, key: tuple[str, str]) -> TltlConfig:
        nu, alpha = PAPER_NOISE_STEP.get(key[0], (0.04, 0.3))
        return replace(
            self,
            noise=nu if self.noise is None else self.noise,
            step_size=alpha if self.step_size is None else self.step_size,
        )


class Tltl(RolloutMethod):
    """TLTL as a method (``--method tltl``): one stateless policy, exportable as a plain MLP."""

    name = "tltl"
    config_cls = TltlConfig

    def product_task(self, cfg: TltlConfig, bound: Any, horizon: int) -> TltlTask:
        return TltlTask(bound.task.spec, bound.fns, bound.sim, horizon)


@dataclass
class TltlTask:
    """Rollouts of a Markov policy scored by their robustness (a :class:`ProductTask`)."""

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
