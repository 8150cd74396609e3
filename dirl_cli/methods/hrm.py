"""HRM (Toro Icarte et al. 2020): options for the edges of the spec's reward machine,
chosen by a high-level controller.

**Options.** One option per non-loop machine edge u1 -> u2 (edges into the sink included,
as in the reference; the controller learns not to pick them). All options share one TD3
agent (:mod:`dirl_cli.algos.td3_agent`; the paper used DDPG, see
:mod:`dirl_cli.methods.reward_machines` for why TD3) whose input is the features with a
one-hot of the option appended. An option runs until the machine leaves u1 or the episode
ends. Every real step (s, a, s') is an experience of *every* option, from its own u1:

    r_o = r_RM(u1, s') + r_max [delta(u1, L(s')) = u2] + r_min [the machine left u1 elsewhere],

terminal when the machine left u1. The end of the episode is a truncation (the critic
bootstraps), where the reference also paid r_min. ``r_min`` defaults to -1000, the value
the reference's scripts meant to pass: they spell the flag ``--r_mix``, so the runs the
DiRL paper plotted used the default 0. ``r_min: 0`` reproduces those.

**Controller** (``controller``). ``tabular`` (the default): a Q over (machine state,
option), invalid options masked, epsilon-greedy (0.1), with the SMDP update
Q(u, o) += lr (R + gamma^k max_o' Q(u', o') - Q(u, o)), R the discounted machine reward
over the option's k steps (no bootstrap when u' is the terminal state or the sink). At the
machine's level the choice depends only on u, so a table holds the values a network would
approximate, with no hyperparameters beyond a step size. ``dqn``: the reference's DQN on
the features + one-hot(u) (:mod:`dirl_cli.algos.hrm_dqn`), with the same masking,
exploration and SMDP target, whose choice may also depend on where in the state space the
machine state was entered. docs/reward-machine-methods.md compares the two on phi5.
Either way the rollout policy chooses greedily, from the observation at which the machine
state changed.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dirl_cli.algos.hrm_dqn import DQNChooser, DQNController
from dirl_cli.algos.numpy_nn import n_params
from dirl_cli.algos.td3_agent import TD3Agent
from dirl_cli.core.errors import CheckpointError, TrainingError
from dirl_cli.core.limits import (
    MAX_WIDTH,
)
from dirl_cli.methods.base import MethodBase, TrainContext
from dirl_cli.methods.product import (
    check_replay_size,
    count_step,
    episode_horizon,
    one_hot,
    run_product,
    task_machine,
)
from dirl_cli.methods.reward_machines import load_actor
from dirl_cli.rm import LOOP
from dirl_cli.rm.step import MachineStepper
from dirl_cli.run.record import RunManifest
from dirl_cli.task.method_config import HRMConfig

if TYPE_CHECKING:  # annotations only: a method module never imports the binding layer
    from dirl_cli.task.bind import Bound


def machine_options(stepper: MachineStepper) -> list[tuple[int, int]]:
    """The options: every non-loop edge (u1, u2) out of a live machine state."""
    live = set(stepper.live_states.tolist())
    return [(t.src, t.dst) for t in stepper.machine.transitions if t.kind != LOOP and t.src in live]


class OptionPolicy:
    """The HRM policy as a RolloutPolicy: each rollout keeps its machine state and the
    option the controller chose there (greedily, from the observation at that moment),
    re-chosen whenever the state changes. ``choose(obs, u)`` gives options for live states."""

    def __init__(self, actor: Any, stepper: MachineStepper, options, choose):
        self.actor, self.stepper, self.options, self.choose = actor, stepper, options, choose
        self.n_opt = len(options)

    def _choose(self, obs: np.ndarray, u: np.ndarray) -> np.ndarray:
        out = np.full(len(u), -1, dtype=np.int64)
        live = ~self.stepper.done(u)
        if live.any():
            out[live] = self.choose(obs[live], u[live])
        return out

    def reset(self, obs: np.ndarray) -> None:
        self.u = self.stepper.reset(obs)
        self.o = self._choose(obs, self.u)
        self.changes = np.zeros(len(obs), dtype=np.int64)

    @property
    def finished(self) -> np.ndarray:
        return self.stepper.done(self.u)

    @property
    def progress(self) -> np.ndarray:
        return self.changes

    def act(self, obs: np.ndarray) -> np.ndarray:
        a = self.actor.act(np.concatenate([obs, one_hot(self.o, self.n_opt)], axis=1))
        a[self.finished] = 0.0
        return a

    def observe(self, obs: np.ndarray, stepped: np.ndarray) -> None:
        rows = np.flatnonzero(stepped)
        if not len(rows):
            return
        u2 = self.stepper.step(self.u[rows], obs[rows])[0]
        moved = rows[u2 != self.u[rows]]
        self.u[rows] = u2
        self.changes[moved] += 1
        self.o[moved] = self._choose(obs[moved], self.u[moved])


class TableChooser:
    """The greedy choice of a Q table over (machine state, option), invalid options masked."""

    def __init__(self, q: np.ndarray, valid: np.ndarray):
        self.q, self.valid = q, valid

    def __call__(self, obs: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.where(self.valid[u], self.q[u], -np.inf).argmax(axis=1)


def _valid_mask(stepper: MachineStepper, options) -> np.ndarray:
    valid = np.zeros((stepper.machine.n_states, len(options)), dtype=bool)
    for i, (src, _) in enumerate(options):
        valid[src, i] = True
    return valid


class _HRMLearner:
    def __init__(self, bound: Bound, cfg: HRMConfig):
        self.bound, self.cfg = bound, cfg
        self.machine, self.stepper = task_machine(bound)
        self.options = machine_options(self.stepper)
        if not self.options:
            raise TrainingError("the reward machine has no edge to learn an option for")
        self.horizon = episode_horizon(self.machine, cfg)
        self.sim = sim = bound.sim
        self.n_opt = len(self.options)
        rng = np.random.default_rng([bound.task.seed, 40])
        self.agent = TD3Agent(
            sim.obs_dim + self.n_opt, sim.act_dim, sim.act_low, sim.act_high,
            cfg.td3(self.n_opt), rng, sim.obs_dim,
        )  # fmt: skip
        self.q = np.zeros((self.machine.n_states, self.n_opt))
        self.valid = _valid_mask(self.stepper, self.options)
        self.dqn = None
        if cfg.controller == "dqn":
            self.dqn = DQNController(
                sim.obs_dim, self.valid, cfg, np.random.default_rng([bound.task.seed, 41])
            )
        self.live = live = {int(u): j for j, u in enumerate(self.stepper.live_states)}
        self.col = np.array([live[src] for src, _ in self.options])  # option -> live column
        self.src = np.array([s for s, _ in self.options])
        self.dst = np.array([d for _, d in self.options])
        self.env_steps = self.episodes = self.pending = 0

    def _choose(self, obs: np.ndarray, u: int, rng: np.random.Generator) -> int:
        valid = np.flatnonzero(self.valid[u])
        if rng.random() < self.cfg.controller_epsilon:
            return int(rng.choice(valid))
        if self.dqn is not None:
            return int(self.dqn.choose(obs, np.array([u]))[0])
        return int(valid[np.argmax(self.q[u, valid])])

    def _learn(self, start, u: int, o: int, ret: float, disc: float, obs, u2: int, ended: bool):
        """The controller's update for option ``o`` chosen at (``start``, ``u``) that ran to
        (``obs``, ``u2``) with return ``ret`` and discount ``disc`` (``ended``: no bootstrap)."""
        if self.dqn is not None:
            self.dqn.add(start, u, o, ret, disc, obs, u2, ended)
        else:
            self._update_q(u, o, ret, disc, None if ended else u2)

    def _update_q(self, u: int, o: int, ret: float, disc: float, nxt: int | None) -> None:
        target = ret
        if nxt is not None:
            target += disc * float(self.q[nxt, self.valid[nxt]].max())
        self.q[u, o] += self.cfg.controller_lr * (target - self.q[u, o])

    def _option_rows(self, obs, a, nxt, cf=None):
        """Every option's experience of the real step (obs, a, nxt); ``cf``: the step's
        counterfactual, when it was computed already."""
        cfg = self.cfg
        cf = self.stepper.counterfactual(nxt) if cf is None else cf
        v = cf.next_states[0, self.col]
        r = cf.rewards[0, self.col] + cfg.r_max * (v == self.dst)
        r = r + cfg.r_min * ((v != self.src) & (v != self.dst))
        eye = np.eye(self.n_opt)
        x = np.concatenate([np.repeat(obs, self.n_opt, 0), eye], axis=1)
        x2 = np.concatenate([np.repeat(nxt, self.n_opt, 0), eye], axis=1)
        return x, np.repeat(a, self.n_opt, 0), r, x2, v != self.src

    def episode(self, rng: np.random.Generator) -> None:
        cfg, st, sim = self.cfg, self.stepper, self.sim
        g = cfg.controller_gamma
        obs = sim.reset(sim.initial_states(1, rng))
        u = int(st.reset(obs)[0])
        o = -1 if st.done(np.array([u]))[0] else self._choose(obs, u, rng)
        ret, disc, k, start = 0.0, 1.0, 0, obs
        for _ in range(self.horizon):
            if o < 0 or self.env_steps >= cfg.env_steps:
                break
            if self.env_steps < cfg.learning_starts:
                a = rng.uniform(sim.act_low, sim.act_high, size=(1, sim.act_dim))
            else:
                x = np.concatenate([obs, one_hot(np.array([o]), self.n_opt)], axis=1)
                a = self.agent.act(x, rng)
            nxt = sim.step(a)
            cf = st.counterfactual(nxt)  # the real step is the column of its machine state
            j = self.live[u]
            u2a, r = cf.next_states[:, j], cf.rewards[:, j]
            u2 = int(u2a[0])
            self.agent.add(*self._option_rows(obs, a, nxt, cf))
            ret += disc * float(r[0])
            disc *= g
            k += 1
            count_step(self, cfg)
            if u2 != u:
                ended = bool(st.done(u2a)[0])
                self._learn(start, u, o, ret, disc, nxt, u2, ended)
                o = -1 if ended else self._choose(nxt, u2, rng)
                ret, disc, k, start = 0.0, 1.0, 0, nxt
            obs, u = nxt, u2
        if o >= 0 and k > 0:  # truncated inside an option: bootstrap from where it stands
            self._learn(start, u, o, ret, disc, obs, u, False)
        self.episodes += 1

    def rollout_policy(self) -> OptionPolicy:
        return OptionPolicy(self.agent.policy(), self.stepper, self.options, self.chooser())

    def chooser(self):
        """The controller's current greedy choice."""
        if self.dqn is not None:
            return DQNChooser(self.dqn.p, self.dqn.dims, self.valid)
        return TableChooser(self.q.copy(), self.valid)

    def state(self) -> tuple[dict[str, Any], dict[str, Any]]:
        tensors = self.agent.state()
        if self.dqn is None:
            tensors["controller.q"] = self.q.copy()
        else:
            tensors.update(self.dqn.state())
        counters = {"env_steps": self.env_steps, "episodes": self.episodes, "pending": self.pending}
        return tensors, counters

    def load_state(self, tensors: dict[str, Any], data: dict[str, Any]) -> None:
        self.agent.load_state(tensors)
        if self.dqn is not None:
            self.dqn.load_state(tensors)
        else:
            q = np.asarray(tensors["controller.q"], dtype=np.float64)
            if q.shape != self.q.shape:
                raise ValueError("the controller's table does not fit the machine")
            self.q = q.copy()
        self.env_steps, self.episodes = int(data["env_steps"]), int(data["episodes"])
        self.pending = int(data["pending"])

    def final(self) -> tuple[dict[str, Any], dict[str, Any]]:
        tensors, arch = self.agent.policy().to_state()
        tensors = {f"actor.{k}": v for k, v in tensors.items()}
        rec: dict[str, Any] = {"architecture": arch, "options": [list(o) for o in self.options]}
        if self.dqn is None:
            tensors["controller.q"] = self.q.copy()
        else:
            tensors["controller.dqn"] = self.dqn.p.copy()
            rec["controller"] = {"kind": "dqn", "dims": list(self.dqn.dims)}
        return tensors, rec


class HRM(MethodBase):
    """HRM (module docstring)."""

    name = "hrm"

    def check(self, bound: Bound) -> None:
        """The machine compiles within its budget and the replay sizes fit (before a run)."""
        cfg = bound.task.method_config or HRMConfig()
        n = len(machine_options(task_machine(bound)[1]))
        check_replay_size(bound, cfg, "hrm", n, "options", n)

    def train(self, ctx: TrainContext) -> RunManifest:
        cfg = ctx.bound.task.method_config or HRMConfig()
        learner = _HRMLearner(ctx.bound, cfg)
        extra = {
            "learner": "td3",
            "controller": cfg.controller,
            "machine_states": learner.machine.n_states,
            "episode_horizon": learner.horizon,
            "options": [f"q{a}->q{b}" for a, b in learner.options],
        }
        return run_product(ctx, learner, cfg, extra)

    def load_policy(self, run_dir: Path, manifest: RunManifest, bound: Bound) -> OptionPolicy:
        from dirl_cli.methods.product import load_final

        actor, rec = load_actor(run_dir, manifest, prefix="actor.")
        _, stepper = task_machine(bound)
        options = machine_options(stepper)
        if [list(o) for o in options] != rec.get("options"):
            raise CheckpointError(f"{run_dir}: the saved options do not fit the task's machine")
        tensors, _ = load_final(run_dir, manifest)
        valid = _valid_mask(stepper, options)
        ctl = rec.get("controller")
        if ctl is None:  # tabular (every run before the DQN controller)
            q = np.asarray(tensors.get("controller.q"), dtype=np.float64)
            if q.shape != valid.shape:
                raise CheckpointError(f"{run_dir}: the saved controller does not fit the task")
            return OptionPolicy(actor, stepper, options, TableChooser(q, valid))
        dims = ctl.get("dims") if isinstance(ctl, dict) else None
        params = tensors.get("controller.dqn")
        if (
            not isinstance(dims, list)
            or ctl.get("kind") != "dqn"
            or len(dims) < 2
            or not all(isinstance(d, int) and 0 < d <= MAX_WIDTH for d in dims[1:-1])
            or dims[0] != bound.sim.obs_dim + stepper.machine.n_states
            or dims[-1] != len(options)
            or params is None
            or np.asarray(params).shape != (n_params(dims, 1),)
        ):
            raise CheckpointError(f"{run_dir}: the saved controller does not fit the task")
        return OptionPolicy(actor, stepper, options, DQNChooser(params, dims, valid))
