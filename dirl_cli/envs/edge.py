"""One edge of the abstract graph as a batched RL task (paper, appendix "Shaped Rewards").

An :class:`EdgeTask` says where episodes start (a pool of stored simulator states, drawn
uniformly), which region to reach (the target predicate's quantitative function), which
trajectories are safe (``always b`` or ``b1 then b2``), and the step budget. An
:class:`EdgeVecEnv` runs ``n`` episodes of it in lockstep on a :class:`VecSim` and keeps
the exact Boolean monitor of the edge (target reached while the prefix is safe) next to
the shaped reward R_reach + R_safe.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dirl_cli.envs.base import VecSim
from dirl_cli.predicates import QuantFn

# Rewards are built from predicate values; +-inf (``true``/``false``) are clipped to this.
REWARD_CLIP = 1e3


@dataclass
class EdgeTask:
    """Everything a learner needs to train the policy of one edge."""

    sim: VecSim
    start_states: np.ndarray  # (m, state_dim) pool; episodes start from uniform draws
    target: QuantFn  # quantitative value of the target region's predicate
    safe_first: QuantFn  # ``always b``: b; ``b1 then b2``: b1
    safe_second: QuantFn | None  # ``b1 then b2``: b2; None for ``always b``
    horizon: int  # at most this many steps per episode
    needs_step: bool  # True when the source vertex is not initial: success needs >= 1 step
    violation_penalty: float = 0.0  # extra reward once, at the step safety is lost for good
    end_on_violation: bool = True  # stop an episode when it can no longer succeed
    name: str = "edge"

    @property
    def obs_dim(self) -> int:
        return self.sim.obs_dim

    @property
    def act_dim(self) -> int:
        return self.sim.act_dim


def _q(fn: QuantFn, obs: np.ndarray) -> np.ndarray:
    return np.clip(np.asarray(fn(obs), dtype=np.float64), -REWARD_CLIP, REWARD_CLIP)


class EdgeVecEnv:
    """``n`` episodes of an :class:`EdgeTask`, stepped together.

    After :meth:`reset`, each :meth:`step` returns ``(obs, reward, done, success)``.
    ``done`` episodes stay done (their reward is 0 and their state is frozen) until the next
    reset. ``success[i]`` is True once episode ``i`` reached the target while its prefix was
    safe; ``steps_taken`` counts the environment steps really simulated.
    """

    def __init__(self, task: EdgeTask, n: int):
        self.task = task
        self.n = n
        self.steps_taken = 0

    def reset(self, rng: np.random.Generator, states: np.ndarray | None = None) -> np.ndarray:
        task = self.task
        if states is None:
            idx = rng.integers(0, len(task.start_states), size=self.n)
            states = task.start_states[idx]
        self.obs = task.sim.reset(np.asarray(states, dtype=np.float64))
        n = self.n
        self.t = 0
        b1 = _q(task.safe_first, self.obs) > 0
        # psi: b1 held on every state so far. ok: the prefix is in the safe set.
        self.psi = b1.copy()
        if task.safe_second is None:
            self.ok = b1.copy()
        else:  # b1 then b2 needs at least one b2 state after the b1 part
            self.ok = np.zeros(n, dtype=bool)
        self.success = np.zeros(n, dtype=bool)
        self.done = np.zeros(n, dtype=bool)
        if not task.needs_step:
            self.success = self.ok & (_q(task.target, self.obs) > 0)
        self.done = self.success | (task.end_on_violation & ~(self.psi | self.ok))
        return self.obs

    def _safe_reward(self, obs: np.ndarray, psi_before: np.ndarray) -> np.ndarray:
        task = self.task
        if task.safe_second is None:
            return np.minimum(0.0, _q(task.safe_first, obs))
        both = np.maximum(_q(task.safe_first, obs), _q(task.safe_second, obs))
        return np.where(psi_before, np.minimum(0.0, both), np.minimum(0.0, _q(task.safe_second, obs)))

    def step(self, actions: np.ndarray):
        task = self.task
        active = ~self.done
        self.steps_taken += int(active.sum())
        obs = task.sim.step(actions, active)
        self.t += 1
        psi_before = self.psi
        b1 = _q(task.safe_first, obs) > 0
        if task.safe_second is None:
            ok = self.ok & b1
        else:
            b2 = _q(task.safe_second, obs) > 0
            ok = b2 & (self.psi | self.ok)
        psi = self.psi & b1
        hit = _q(task.target, obs)
        reward = hit + self._safe_reward(obs, psi_before)
        lost = (self.psi | self.ok) & ~(psi | ok)  # safety lost for good at this step
        reward = reward + np.where(lost, task.violation_penalty, 0.0)
        success = active & ok & (hit > 0)
        reward = np.where(active, reward, 0.0)
        # freeze finished episodes' bookkeeping
        self.psi = np.where(active, psi, self.psi)
        self.ok = np.where(active, ok, self.ok)
        self.success = self.success | success
        dead = ~(self.psi | self.ok)
        self.done = self.done | success | (self.t >= task.horizon)
        if task.end_on_violation:
            self.done = self.done | dead
        self.obs = obs
        return obs, reward, self.done.copy(), self.success.copy()
