"""One edge of the abstract graph as a batched RL task (paper, appendix "Shaped Rewards").

An :class:`EdgeTask` says where episodes start (a pool of stored simulator states, drawn
uniformly), which region to reach (the target predicate's quantitative function), which
trajectories are safe (``always b`` or ``b1 then b2``), and the step budget. An
:class:`EdgeVecEnv` runs ``n`` episodes of it in lockstep on a :class:`VecSim` and keeps
the exact Boolean monitor of the edge (target reached while the prefix is safe) next to
the shaped reward.

The reward of a step s -> s' is the paper's R_reach + R_safe,

    R_reach = [[target]]_q(s')   (or the task's ``reach_reward``: rooms, along the route),
    R_safe  = min(0, [[b]]_q(s'))                       for always b,
              min(0, [[b1 or b2]]_q(s')) while psi,      for b1 then b2,
              min(0, [[b2]]_q(s'))       once not psi.

Safety (the step where the prefix leaves the safe set for good, so that no continuation
can succeed): by default the episode ends there and that step's reward is charged for
each remaining step too, as if the agent had stayed where it broke safety
(``absorb_violation``). Ending without that charge *rewards* violating, since the
remaining steps' negative reach rewards are skipped; the charge fixes it in the reward's
own units, with no constant to tune (measured: docs/benchmarks.md, "Safety in the shaped
reward").
With ``violation_floor`` F set, each remaining step is charged F instead: the least
reward any step can earn (``train.violation_worst``, :func:`dirl_cli.methods.edges.violation_floor`),
so a rollout that stays safe longer never scores below one that broke safety earlier, and
a learner sees how long its rollouts stayed safe (CartPole's ``ensuring upright``: the
violating step's own reward charges falling no more than standing still; docs/benchmarks.md,
"CartPole: ensuring upright").
``violation_penalty`` (once, at that step) and ``unsafe_penalty`` (every later step of
an episode that goes on) are there for experiments; both default to 0.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from dirl_cli.core.limits import MAX_STEPS
from dirl_cli.core.numeric import clip_ufunc as _clip_ufunc
from dirl_cli.envs.base import VecSim
from dirl_cli.predicates import QuantFn
from dirl_cli.predicates.bind import ConstValue

# Rewards are built from predicate values; +-inf (``true``/``false``) are clipped to this.
REWARD_CLIP = 1e3


ROUTE_FIT = 1.1
"""An edge whose route takes at most this times ``train.steps_per_edge`` steps at full
speed keeps that horizon (the 9-rooms obstacle edge, 22 route steps, trains at 21: 24/24
seeds, docs/benchmarks.md)."""
ROUTE_PACE = 1.3
"""A longer edge gets this times its route's steps: learned rollouts do not follow the
route at full speed (the 16-rooms-blocked 3-door U-turn, 28 route steps: 0/9 runs at 21
steps, 5/6 first tries at 34, 6/6 at 37; docs/benchmarks.md, "An edge's horizon from its
route")."""


def horizon_for(need: float, set_horizon: int) -> int:
    """The step limit of an edge whose route takes ``need`` steps at full speed: the set one
    while the route fits it (:data:`ROUTE_FIT`), else :data:`ROUTE_PACE` x ``need``."""
    if not np.isfinite(need) or need <= ROUTE_FIT * set_horizon:
        return set_horizon
    return min(MAX_STEPS, int(np.ceil(ROUTE_PACE * need)))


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
    end_on_violation: bool = True  # stop an episode when it can no longer succeed
    absorb_violation: bool = True  # ...and charge its remaining steps the violating step's reward
    violation_floor: float | None = None  # ...or this, per remaining step (None: that reward)
    violation_penalty: float = 0.0  # added once, at the step safety is lost for good
    unsafe_penalty: float = 0.0  # added on every later step of an episode that goes on unsafe
    name: str = "edge"
    # The reach part of the reward, when it is not the target's value (rooms: the value
    # shaped along the route, envs/rooms/route.py); success is judged by ``target`` alone.
    reach_reward: QuantFn | None = None
    # Sims that cannot restore states: prefix(states, rng) -> (obs, ready, env steps) drives the
    # batch towards ``states`` by replaying the path to the source (planning/replay.py); copies
    # that are not ready start done and failed. None: ``sim.reset(states)``.
    prefix: Callable[..., tuple[np.ndarray, np.ndarray, int]] | None = None
    # Env steps spent making this task (the rollouts that measured its atoms' scales,
    # dirl_cli/predicates/balance.py): whoever trains it counts them with its own.
    probe_env_steps: int = 0

    @property
    def obs_dim(self) -> int:
        return self.sim.obs_dim

    @property
    def act_dim(self) -> int:
        return self.sim.act_dim


# The constants of the step as 0-d float64 arrays: the same numbers as the Python floats in
# every operation on float64 arrays, and numpy takes a 0-d array about twice as fast as a
# Python float at these batch sizes (docs/benchmarks.md, "Rooms: CPU per env step, second
# pass")
_LO, _HI, _ZERO = np.array(-REWARD_CLIP), np.array(REWARD_CLIP), np.array(0.0)


def _q(fn: QuantFn, obs: np.ndarray) -> np.ndarray:
    return _clip(np.asarray(fn(obs), dtype=np.float64))


def _clip(value: np.ndarray) -> np.ndarray:
    return _clip_ufunc(value, _LO, _HI)  # one call: the same numbers as maximum then minimum


def _const(fn: QuantFn) -> float | None:
    """The value of a predicate that is the same everywhere (``true``, ``false``), or None."""
    return float(fn.value) if isinstance(fn, ConstValue) else None


class EdgeVecEnv:
    """``n`` episodes of an :class:`EdgeTask`, stepped together.

    After :meth:`reset`, each :meth:`step` returns ``(obs, reward, done, success)``.
    ``done`` episodes stay done (their reward is 0 and their state is frozen) until the next
    reset. ``success[i]`` is True once episode ``i`` reached the target while its prefix was
    safe; ``steps_taken`` counts the environment steps really simulated (done episodes are
    not stepped), summed over every reset of this object. ``closest[i]`` is the highest
    target value episode ``i`` has seen (start state included): how close it came to the
    target region, whatever its safety; ``progress[i]`` the same for the reach reward
    (equal to ``closest`` unless the task shapes it along a route).
    """

    def __init__(self, task: EdgeTask, n: int):
        self.task = task
        self.n = n
        self.steps_taken = 0
        # Safety ``true`` (``always true``, ``true then true``: most edges): every step of an
        # episode keeps psi true, makes ok true and unsafe false, and R_safe is 0, so
        # :meth:`step` sets them without evaluating anything; a reach reward that shapes the
        # target's own value is given it instead of computing it again (docs/benchmarks.md,
        # "Rooms: CPU per env step")
        self._always_true = _const(task.safe_first) == np.inf and (
            task.safe_second is None or _const(task.safe_second) == np.inf
        )
        # a constant part of the safety is its clipped value, a number (the same for every
        # episode, so the same numbers as the array of it)
        self._first, self._second = (
            None if (c := _const(fn)) is None else min(max(c, -REWARD_CLIP), REWARD_CLIP)
            for fn in (task.safe_first, task.safe_second)
        )
        # Where the observation is the state (envs.base.ObservedStates, read as
        # abilities.get reads a simulator's) and inactive rows keep theirs (VecSim.step), a
        # done episode's target and reach values are the ones already in closest and
        # progress: the running maxima need no mask (the same numbers: max(c, v) is c where
        # v <= c, -0.0 and NaN included, as each value was taken in when it was reached)
        self._frozen = task.prefix is None and bool(getattr(task.sim, "states_observed", False))
        rr = task.reach_reward
        self._shaped = (
            rr.given_target
            if rr is not None and getattr(rr, "target", None) is task.target
            and callable(getattr(rr, "given_target", None))
            else None
        )  # fmt: skip

    def reset(self, rng: np.random.Generator, states: np.ndarray | None = None) -> np.ndarray:
        """Start ``n`` episodes from ``states`` (default: uniform draws from the start pool)."""
        task = self.task
        if states is None:
            idx = rng.integers(0, len(task.start_states), size=self.n)
            states = task.start_states[idx]
        ready = None
        if task.prefix is None:
            self.obs = task.sim.reset(np.asarray(states, dtype=np.float64))
        else:
            self.obs, ready, steps = task.prefix(np.asarray(states, dtype=np.float64), rng)
            self.steps_taken += int(steps)
        n = self.n
        self.t = 0
        b1 = _q(task.safe_first, self.obs) > 0
        # psi: b1 held on every state so far. ok: the prefix is in the safe set.
        self.psi = b1
        if task.safe_second is None:  # always b: ok and psi are the same (see _safety)
            self.ok = b1
        else:  # b1 then b2 needs at least one b2 state after the (non-empty) b1 part
            self.ok = np.zeros(n, dtype=bool)
        self.unsafe = ~(self.psi | self.ok)  # no continuation of the prefix can be safe
        self.closest = _q(task.target, self.obs)
        self.progress = (
            self.closest.copy() if task.reach_reward is None else _q(task.reach_reward, self.obs)
        )
        if task.needs_step:
            self.success = np.zeros(n, dtype=bool)
        else:
            self.success = self.ok & (self.closest > 0)
        self.done = self.success | (self.unsafe if task.end_on_violation else False)
        if ready is not None:
            self.success &= ready
            self.done |= ~ready
        return self.obs

    def step(self, actions: np.ndarray):
        """Step the episodes that are not done; return ``(obs, reward, done, success)``."""
        task = self.task
        active = ~self.done
        self.steps_taken += int(np.count_nonzero(active))
        obs = task.sim.step(actions, active)
        self.t += 1
        raw = np.asarray(task.target(obs), dtype=np.float64)
        hit = _clip(raw)
        if task.reach_reward is None:
            reach = hit
        elif self._shaped is not None:
            shaped = self._shaped(obs, raw)
            reach = hit if shaped is raw else _clip(np.asarray(shaped, dtype=np.float64))
        else:
            reach = _q(task.reach_reward, obs)
        if self._always_true:  # psi stays true (from reset), unsafe false, R_safe = 0
            reward = np.add(reach, _ZERO)  # as reach + min(clip(inf), 0): -0.0 becomes 0.0
            np.logical_or(self.ok, active, out=self.ok)
            success = np.greater(hit, _ZERO)
            success &= active
        else:
            reward, success = self._safety(obs, active, reach, hit)
        # finished episodes keep their bookkeeping and earn nothing
        np.copyto(reward, _ZERO, where=self.done)
        if self._frozen:
            np.maximum(self.closest, hit, out=self.closest)
            np.maximum(self.progress, reach, out=self.progress)
        else:
            np.copyto(self.closest, np.maximum(self.closest, hit), where=active)
            np.copyto(self.progress, np.maximum(self.progress, reach), where=active)
        self.success |= success
        done = self.done | success
        if self.t >= task.horizon:
            done.fill(True)
        elif task.end_on_violation and not self._always_true:  # (unsafe stays false)
            done |= self.unsafe
        self.done = done
        self.obs = obs
        return obs, reward, done.copy(), self.success.copy()

    def _safety(self, obs, active, reach, hit):
        """The reward with R_safe and the safety charges, and the steps' successes; updates
        psi, ok and unsafe of the active episodes."""
        task = self.task
        v1 = self._first if self._first is not None else _q(task.safe_first, obs)
        b1 = v1 > _ZERO
        if task.safe_second is None:
            return self._always(v1, b1, active, reach, hit)
        else:
            v2 = self._second if self._second is not None else _q(task.safe_second, obs)
            ok = (v2 > _ZERO) & (self.psi | self.ok)
            r_safe = np.minimum(np.where(self.psi, np.maximum(v1, v2), v2), _ZERO)
        psi = self.psi & b1
        reward = reach + r_safe  # never -0.0 (r_safe is 0.0 or below), so adding 0.0 is a no-op
        unsafe = ~(psi | ok)
        lost = unsafe & ~self.unsafe
        reward = self._charged(reward, lost)
        success = np.greater(hit, _ZERO)
        success &= ok
        success &= active
        # the active episodes' new values, in place (psi, ok and unsafe are this object's own)
        np.copyto(self.psi, psi, where=active)
        np.copyto(self.ok, ok, where=active)
        np.copyto(self.unsafe, unsafe, where=active)
        return reward, success

    def _charged(self, reward: np.ndarray, lost: np.ndarray) -> np.ndarray:
        """``reward`` (in place) with the charges of the episodes that lose safety for good
        at this step (``lost``) and of those already unsafe."""
        task = self.task
        if task.end_on_violation and task.absorb_violation and np.count_nonzero(lost):
            charge = reward if task.violation_floor is None else task.violation_floor
            reward += np.where(lost, (task.horizon - self.t) * charge, 0.0)  # as if it stayed
        if task.violation_penalty:
            reward += np.where(lost, task.violation_penalty, 0.0)
        if task.unsafe_penalty:
            reward += np.where(self.unsafe, task.unsafe_penalty, 0.0)
        return reward

    def _always(self, v1, b1, active, reach, hit):
        """:meth:`_safety` of ``always b``, in fewer calls: psi and ok start as the same
        array (b1 at reset) and take the same update (``& b1``), so psi | ok is ok, unsafe is
        not ok (at reset and after every update, inactive rows included) and the episodes
        that lose safety are those where ok turns false."""
        ok = self.ok & b1
        reward = reach + np.minimum(v1, _ZERO)  # never -0.0, as in _safety
        lost = np.greater(self.ok, ok)  # unsafe & ~self.unsafe
        reward = self._charged(reward, lost)
        success = np.greater(hit, _ZERO)
        success &= ok
        success &= active
        np.copyto(self.ok, ok, where=active)  # psi too: the same array
        np.logical_not(self.ok, out=self.unsafe)
        return reward, success


def roll_out(
    task: EdgeTask,
    policy: Any,
    episodes: int,
    rng: np.random.Generator,
    *,
    batch: int | None = None,
    env: EdgeVecEnv | None = None,
    need: int = 0,
    on_batch: Callable[[EdgeVecEnv], None] | None = None,
) -> tuple[int, int, int]:
    """Roll ``policy`` (anything with ``act``) out on fresh episodes of ``task`` and count
    the successes: the one place dirl does so. Returns (successes, rollouts, env steps).

    Episodes run in batches: of ``env.n`` in ``env`` when one is given (the last batch may
    overshoot ``episodes``; ``env.steps_taken`` keeps counting across calls), else of
    ``batch`` (default: all at once) in a fresh :class:`EdgeVecEnv` each, the last one
    trimmed to exactly ``episodes``. Stops early once ``need`` successes are out of reach.
    ``on_batch(env)`` sees each finished batch (``env.success``, the simulator's states).
    """
    wins = tried = steps = 0
    while tried < episodes:
        e = env if env is not None else EdgeVecEnv(task, min(batch or episodes, episodes - tried))
        before = e.steps_taken
        obs = e.reset(rng)
        while not e.done.all():
            obs, _, _, _ = e.step(policy.act(obs))
        wins += int(np.count_nonzero(e.success))
        tried += e.n
        steps += e.steps_taken - before
        if on_batch is not None:
            on_batch(e)
        if tried - wins > episodes - need:
            break
    return wins, tried, steps
