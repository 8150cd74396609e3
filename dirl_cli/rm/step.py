"""Batched stepping of a reward machine over observations (numpy only).

The atoms are evaluated once per step with the environment's vectorised quantitative
functions (:func:`dirl_cli.predicates.bind.bind_atoms`); an atom holds iff its value is
> 0 (the sign rule). Loop rewards are the quantitative value of the state's target,
compiled with :func:`dirl_cli.predicates.bind.compile_pred`.

The machine reads every state of a trajectory, the first one included: :meth:`reset`
reads s_0 (no reward: no action was taken), :meth:`step` reads s_{t+1} after an action.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from dirl_cli.predicates import QuantFn
from dirl_cli.predicates.bind import compile_pred
from dirl_cli.rm.machine import LOOP, LOSS, PROGRESS, RewardMachine
from dirl_cli.spec.ast import Atom


@dataclass(frozen=True)
class Counterfactual:
    """For every live machine state u (``states``, shape (m,)) and every row of a batch of
    next observations (n rows): the next machine state, reward and end flag, (n, m) each."""

    states: np.ndarray
    next_states: np.ndarray
    rewards: np.ndarray
    done: np.ndarray


class MachineStepper:
    """Steps many copies of one reward machine at once."""

    def __init__(self, machine: RewardMachine, fns: Mapping[Atom, QuantFn]):
        missing = [a for a in machine.atoms if a not in fns]
        if missing:
            raise KeyError(f"no quantitative function for atom {missing[0]}")
        self.machine = machine
        self._atom_fns = [fns[a] for a in machine.atoms]
        self._targets = [
            None if t is None else compile_pred(t, dict(fns)) for t in machine.targets
        ]
        # per state: [(dst, kind, [(pos atom indices, neg atom indices), ...]), ...]
        self._out = [
            [
                (t.dst, t.kind, [(_indices(c[0]), _indices(c[1])) for c in t.guard])
                for t in machine.outgoing(u)
            ]
            for u in range(machine.n_states)
        ]
        self._ends = np.zeros(machine.n_states, dtype=bool)
        for u in (machine.terminal, machine.sink):
            if u is not None:
                self._ends[u] = True
        self.live_states = np.array(
            [u for u in range(machine.n_states) if not self._ends[u]], dtype=np.int64
        )

    def labels(self, obs: np.ndarray) -> np.ndarray:
        """(n, k) bool: which of the machine's atoms hold in each observation."""
        obs = np.asarray(obs, dtype=np.float64)
        if not self._atom_fns:
            return np.zeros((len(obs), 0), dtype=bool)
        return np.stack([np.asarray(f(obs)) > 0 for f in self._atom_fns], axis=1)

    def done(self, states: np.ndarray) -> np.ndarray:
        """True where a state is the terminal state or the sink (both absorbing)."""
        return self._ends[np.asarray(states)]

    def reset(self, obs: np.ndarray) -> np.ndarray:
        """Machine states after reading the first observations (n, d)."""
        n = len(obs)
        states = np.full(n, self.machine.initial, dtype=np.int64)
        return self.step_labels(states, self.labels(obs))[0]

    def step_labels(self, states: np.ndarray, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(next states, kind codes) for Boolean labels (n, k); kind code 0 loop,
        1 progress, 2 loss."""
        states = np.asarray(states, dtype=np.int64)
        nxt = np.full(len(states), -1, dtype=np.int64)
        kind = np.zeros(len(states), dtype=np.int8)
        for u in np.unique(states):
            rows = np.flatnonzero(states == u)
            lab = labels[rows]
            todo = np.ones(len(rows), dtype=bool)
            for dst, k, cubes in self._out[u]:
                fire = np.zeros(len(rows), dtype=bool)
                for pos, neg in cubes:
                    fire |= lab[:, pos].all(axis=1) & ~lab[:, neg].any(axis=1)
                fire &= todo
                nxt[rows[fire]] = dst
                kind[rows[fire]] = _KIND_CODE[k]
                todo &= ~fire
            assert not todo.any(), f"state {u}: guards do not cover every letter"
        return nxt, kind

    def step(self, states: np.ndarray, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(next machine states, rewards) after the environment reached ``obs`` (n, d)."""
        obs = np.asarray(obs, dtype=np.float64)
        nxt, kind = self.step_labels(states, self.labels(obs))
        rewards = np.zeros(len(obs), dtype=np.float64)
        rewards[kind == 1] = self.machine.progress_reward
        states = np.asarray(states, dtype=np.int64)
        for u in np.unique(states[kind == 0]):
            target = self._targets[u]
            if target is None:
                continue
            rows = np.flatnonzero((states == u) & (kind == 0))
            rewards[rows] = target(obs[rows])
        return nxt, rewards

    def counterfactual(self, next_obs: np.ndarray) -> Counterfactual:
        """CRM's counterfactual experiences: every live machine state u, as if the machine
        had been in u when the environment reached ``next_obs`` (n, d)."""
        next_obs = np.asarray(next_obs, dtype=np.float64)
        n, m = len(next_obs), len(self.live_states)
        states = np.repeat(self.live_states[None, :], n, axis=0).reshape(-1)
        obs = np.repeat(next_obs, m, axis=0)
        nxt, rew = self.step(states, obs)
        return Counterfactual(
            states=self.live_states.copy(),
            next_states=nxt.reshape(n, m),
            rewards=rew.reshape(n, m),
            done=self.done(nxt).reshape(n, m),
        )


_KIND_CODE = {LOOP: 0, PROGRESS: 1, LOSS: 2}


def _indices(mask: int) -> np.ndarray:
    return np.array([i for i in range(mask.bit_length()) if mask >> i & 1], dtype=np.int64)
