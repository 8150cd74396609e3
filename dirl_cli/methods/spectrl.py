"""SPECTRL (Jothimurugan, Alur, Bastani, NeurIPS 2019): one policy on the product of the
system and the spec's task monitor, trained by ARS on the monitor's shaped reward.

The policy sees the system state, the monitor's registers and (as the choice of network,
one per monitor state, as the reference) the monitor state; besides the action it
outputs one score per out-edge slot, and the monitor takes the best-scored enabled edge
(:mod:`dirl_cli.methods.spectrl_monitor`). The monitor reads every state s_0 .. s_H.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from dirl_cli.algos.rollout_ars import RolloutARSConfig
from dirl_cli.methods.rollout_method import RolloutMethod, paper_key
from dirl_cli.methods.spectrl_monitor import ShapedReward, TaskMonitor
from dirl_cli.predicates.bind import compile_pred
from dirl_cli.spec.ast import Spec
from dirl_cli.task.method_config import SpectrlConfig


def default_config() -> RolloutARSConfig:
    """The reference code's SPECTRL ARS settings for the rooms tasks: ``train.spectrl``'s
    defaults, 1000 iterations."""
    return replace(SpectrlConfig(), iterations=1000)


# the reference code's local reward bound C per paper task
PAPER_C: dict[tuple[str, str], float] = {
    **{("rooms9", f"phi{i + 1}"): c for i, c in enumerate((10.0, 10.0, 9.0, 9.0, 9.0))},
    **{(w, f"phi{i + 1}"): 9.0 for w in ("rooms16-open", "rooms16-blocked") for i in range(5)},
}


class Spectrl(RolloutMethod):
    """SPECTRL as a method (``--method spectrl``): see the module docstring."""

    name = "spectrl"
    config_cls = SpectrlConfig

    def product_task(self, cfg: SpectrlConfig, bound: Any, horizon: int) -> SpectrlTask:
        c = cfg.bound if cfg.bound is not None else PAPER_C.get(paper_key(bound), 10.0)
        return SpectrlTask(
            bound.task.spec, bound.fns, bound.sim, horizon, bound=c, min_reward=cfg.min_reward
        )


@dataclass
class SpectrlTask:
    """The product MDP of ``sim`` and the monitor of ``spec`` (a :class:`~dirl_cli.algos.rollout_ars.ProductTask`)."""

    spec: Spec
    fns: dict
    sim: Any
    horizon: int
    bound: float = 10.0
    """C, the reference's local reward bound ``lb``."""
    min_reward: float = 0.0
    """C_l, added to the shaped reward of a rollout that ends in a non-final state."""

    def __post_init__(self) -> None:
        self.monitor = TaskMonitor(self.spec, self.bound)
        fn = {p: compile_pred(p, self.fns) for p in self.monitor.preds}
        self._fn = fn.__getitem__
        self.in_dim = self.sim.obs_dim + self.monitor.n_regs
        self.extra_dim = self.monitor.max_out
        self.heads = self.monitor.n_states

    def tracker(self, n: int) -> _MonitorTracker:
        return _MonitorTracker(self, n)


class _MonitorTracker:
    def __init__(self, task: SpectrlTask, n: int):
        self.task = task
        self.shaped = ShapedReward(task.monitor, n, task.min_reward)

    def inputs(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.concatenate([obs, self.shaped.v], axis=1), self.shaped.q

    def observe(self, obs: np.ndarray, extra: np.ndarray) -> None:
        self.shaped.observe(self.task.monitor.pred_values(self.task._fn, obs), extra)

    def returns(self) -> np.ndarray:
        return self.shaped.reward()
