"""SPECTRL (Jothimurugan, Alur, Bastani, NeurIPS 2019): one policy on the product of the
system and the spec's task monitor, trained by ARS on the monitor's shaped reward.

The policy sees the system state, the monitor's registers and (as the choice of network,
one per monitor state, as the reference) the monitor state; besides the action it
outputs one score per out-edge slot, and the monitor takes the best-scored enabled edge
(:mod:`dirl_cli.methods.spectrl_monitor`). The monitor reads every state s_0 .. s_H.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np

from dirl_cli.dataclass_yaml import Range
from dirl_cli.methods.rollout_ars import RolloutARSConfig
from dirl_cli.methods.rollout_method import RolloutMethod, RolloutMethodConfig, paper_key
from dirl_cli.methods.spectrl_monitor import ShapedReward, TaskMonitor
from dirl_cli.predicates.bind import compile_pred
from dirl_cli.spec.ast import Spec


def default_config() -> RolloutARSConfig:
    """The reference's SPECTRL ARS settings for the rooms tasks (BASELINES.md section 1)."""
    return RolloutARSConfig(directions=30, top=8, noise=0.05, step_size=0.3, hidden=(30, 30))


# the reference's local reward bound C per paper task (BASELINES.md section 1)
PAPER_C: dict[tuple[str, str], float] = {
    **{("rooms9", f"phi{i + 1}"): c for i, c in enumerate((10.0, 10.0, 9.0, 9.0, 9.0))},
    **{(w, f"phi{i + 1}"): 9.0 for w in ("rooms16-open", "rooms16-blocked") for i in range(5)},
}


@dataclass
class SpectrlConfig(RolloutMethodConfig):
    """``train.spectrl``: the reference's settings (2 x 30 ReLU per monitor state, N 30,
    b 8, nu 0.05, alpha 0.3) as defaults."""

    bound: Annotated[float, Range(0, 1e6, open_lo=True)] | None = None
    """C, the local reward bound; None: the reference's (10 or 9 on the paper's rooms
    tasks), else 10."""
    min_reward: Annotated[float, Range(-1e6, 1e6)] = 0.0
    """C_l, added to the shaped reward of a rollout that ends in a non-final state."""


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
    """The product MDP of ``sim`` and the monitor of ``spec`` (a :class:`ProductTask`)."""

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
