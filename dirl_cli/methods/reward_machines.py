"""QRM and CRM (Toro Icarte et al. 2018, 2020): off-policy RL on the product of the
environment and the reward machine compiled from the spec.

The agent observes the features with the machine state appended as a one-hot (all zeros
once the machine is terminal or in the sink) and is paid by the machine: progress edges
pay a constant, self-loops the quantitative value at s' of the state's next target, edges
into the sink 0 (:mod:`dirl_cli.rm`). A transition is terminal when the machine ends.

* **QRM** stores the real experience only. In the fork the DiRL paper ran, "QRM" is plain
  DDPG on this cross product (docs/reward-machine-methods.md), which is what this is.
* **CRM** ("QRM+CR") adds, for every real step (s, a, s'), the counterfactual experience of
  every live machine state u, (s + u, a, r_u(s'), s' + delta(u, L(s')), done), from
  :meth:`~dirl_cli.rm.step.MachineStepper.experiences`; batch and buffer grow by the number
  of live states, as in the reference. (The reference adds only the states reachable after
  the previous step; every live state is a superset.)

The learner is dirl's TD3 (:mod:`dirl_cli.algos.td3_agent`), not the paper's DDPG: TD3 is
the house's tuned off-policy learner for continuous actions, and is DDPG with three fixes
(twin critics, target smoothing, delayed actor updates). Other settings are the
reference's (2 x 30 networks, lr 1e-4 / 1e-3, tau 0.01, batch 100, 50 gradient steps per
120 env steps, gamma 0.99); its adaptive parameter noise is replaced by Gaussian action
noise of the same scale, and its critic L2 penalty is not used.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dirl_cli.algos.nets import MLPPolicy
from dirl_cli.algos.td3_agent import TD3Agent
from dirl_cli.core.errors import CheckpointError
from dirl_cli.methods.base import MethodBase, TrainContext
from dirl_cli.methods.product import (
    RMConfig,
    check_replay_size,
    count_step,
    episode_horizon,
    load_final,
    run_product,
    task_machine,
)
from dirl_cli.rm.step import MachineStepper
from dirl_cli.run.record import RunManifest

if TYPE_CHECKING:  # annotations only: a method module never imports the binding layer
    from dirl_cli.task.bind import Bound


class MachinePolicy:
    """A policy on (features + one-hot machine state) as a RolloutPolicy: it keeps each
    rollout's machine state; a rollout is finished once its machine is terminal or in the
    sink. ``progress`` is how many letters closer to done the machine got."""

    def __init__(self, actor: Any, stepper: MachineStepper, act_dim: int):
        self.actor, self.stepper, self.act_dim = actor, stepper, act_dim
        dist = stepper.machine.distance
        self._d0 = dist[stepper.machine.initial] or 0
        self._dist = np.array([self._d0 if d is None else d for d in dist], dtype=np.int64)

    def reset(self, obs: np.ndarray) -> None:
        self.u = self.stepper.reset(obs)
        self.best = self._dist[self.u]

    @property
    def finished(self) -> np.ndarray:
        return self.stepper.done(self.u)

    @property
    def progress(self) -> np.ndarray:
        return self._d0 - self.best

    def act(self, obs: np.ndarray) -> np.ndarray:
        x = np.concatenate([obs, self.stepper.one_hot(self.u)], axis=1)
        a = self.actor.act(x)
        a[self.finished] = 0.0
        return a

    def observe(self, obs: np.ndarray, stepped: np.ndarray) -> None:
        rows = np.flatnonzero(stepped)
        if len(rows):
            self.u[rows] = self.stepper.step(self.u[rows], obs[rows])[0]
            self.best = np.minimum(self.best, self._dist[self.u])


class _ProductTD3:
    """TD3 on the product, one real episode at a time (QRM; CRM with ``counterfactual``)."""

    def __init__(self, bound: Bound, cfg: RMConfig, counterfactual: bool):
        self.bound, self.cfg, self.crm = bound, cfg, counterfactual
        self.machine, self.stepper = task_machine(bound)
        self.horizon = episode_horizon(self.machine, cfg)
        sim = bound.sim
        self.sim, self.d = sim, sim.obs_dim
        self.m = len(self.stepper.live_states)
        self.column = {int(u): j for j, u in enumerate(self.stepper.live_states)}
        rng = np.random.default_rng([bound.task.seed, 30])
        copies = self.m if counterfactual else 1
        self.agent = TD3Agent(
            self.d + self.m, sim.act_dim, sim.act_low, sim.act_high, cfg.td3(copies), rng, self.d
        )
        self.env_steps = self.episodes = self.pending = 0

    def _x(self, obs: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.concatenate([obs, self.stepper.one_hot(u)], axis=1)

    def episode(self, rng: np.random.Generator) -> None:
        cfg, st, sim = self.cfg, self.stepper, self.sim
        obs = sim.reset(sim.initial_states(1, rng))
        u = st.reset(obs)
        x = self._x(obs, u)  # the agent's observation: features and machine state
        for _ in range(self.horizon):
            if st.done(u)[0] or self.env_steps >= cfg.env_steps:
                break
            if self.env_steps < cfg.learning_starts:
                a = rng.uniform(sim.act_low, sim.act_high, size=(1, sim.act_dim))
            else:
                a = self.agent.act(x, rng)
            nxt = sim.step(a)
            if self.crm:  # the real step is the counterfactual of its own machine state
                cf = st.counterfactual(nxt)
                j = self.column[u[0]]
                u2, r = cf.next_states[:, j], cf.rewards[:, j]
                x2 = self._x(nxt, u2)
                e = st.experiences(obs, a, nxt, cf)
                self.agent.add(e.obs, e.actions, e.rewards, e.next_obs, e.done)
            else:
                u2, r = st.step(u, nxt)
                x2 = self._x(nxt, u2)
                self.agent.add(x, a, r, x2, st.done(u2))
            obs, u, x = nxt, u2, x2
            count_step(self, cfg)
        self.episodes += 1

    def rollout_policy(self) -> MachinePolicy:
        return MachinePolicy(self.agent.policy(), self.stepper, self.sim.act_dim)

    def state(self) -> tuple[dict[str, Any], dict[str, Any]]:
        counters = {"env_steps": self.env_steps, "episodes": self.episodes, "pending": self.pending}
        return self.agent.state(), counters

    def load_state(self, tensors: dict[str, Any], data: dict[str, Any]) -> None:
        self.agent.load_state(tensors)
        self.env_steps, self.episodes = int(data["env_steps"]), int(data["episodes"])
        self.pending = int(data["pending"])

    def final(self) -> tuple[dict[str, Any], dict[str, Any]]:
        tensors, arch = self.agent.policy().to_state()
        return tensors, {"architecture": arch}


def load_actor(run_dir: Path, manifest: RunManifest, prefix: str = "") -> tuple[MLPPolicy, dict]:
    tensors, rec = load_final(run_dir, manifest)
    try:
        sub = {k[len(prefix) :]: v for k, v in tensors.items() if k.startswith(prefix)}
        return MLPPolicy.from_state(sub, rec["architecture"]), rec
    except (KeyError, ValueError, TypeError) as e:
        raise CheckpointError(
            f"{run_dir}: the final policy does not fit its recorded architecture ({e})"
        ) from None


class _ProductMethod(MethodBase):
    name = "qrm"
    counterfactual = False

    def check(self, bound: Bound) -> None:
        """The machine compiles within its budget and the replay sizes fit (before a run)."""
        cfg = bound.task.method_config or RMConfig()
        m = len(task_machine(bound)[1].live_states)
        copies = m if self.counterfactual else 1
        check_replay_size(bound, cfg, self.name, copies, "live machine states", m)

    def train(self, ctx: TrainContext) -> RunManifest:
        cfg = ctx.bound.task.method_config or RMConfig()
        learner = _ProductTD3(ctx.bound, cfg, self.counterfactual)
        extra = {
            "learner": "td3",
            "machine_states": learner.machine.n_states,
            "episode_horizon": learner.horizon,
            "copies_per_step": learner.m if self.counterfactual else 1,
        }
        return run_product(ctx, learner, cfg, extra)

    def load_policy(self, run_dir: Path, manifest: RunManifest, bound: Bound) -> MachinePolicy:
        actor, _ = load_actor(run_dir, manifest)
        _, stepper = task_machine(bound)
        d = bound.sim.obs_dim + len(stepper.live_states)
        if actor.obs_dim != d:
            raise CheckpointError(f"{run_dir}: the policy reads {actor.obs_dim} inputs, not {d}")
        return MachinePolicy(actor, stepper, bound.sim.act_dim)


class QRM(_ProductMethod):
    """QRM: TD3 on the product, real experience only (the module docstring)."""

    name = "qrm"
    counterfactual = False


class CRM(_ProductMethod):
    """CRM: QRM plus every machine state's counterfactual experience of each real step."""

    name = "crm"
    counterfactual = True
