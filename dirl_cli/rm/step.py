"""Batched stepping of a reward machine over observations (numpy only).

The atoms are evaluated once per step with the environment's vectorised quantitative
functions (:func:`dirl_cli.predicates.bind.bind_atoms`); an atom holds iff its value is
> 0 (the sign rule). Loop rewards are the quantitative value of the state's target,
computed from those same atom values by :func:`dirl_cli.spec.semantics.quantitative`
(the rules of :func:`dirl_cli.predicates.bind.compile_pred`: min, max, minus, +-inf,
without evaluating an atom twice); a loss into a live state pays that state's loop reward,
an edge into the sink the machine's ``sink_reward`` (:mod:`dirl_cli.rm.machine`).

The machine reads every state of a trajectory, the first one included:
:meth:`MachineStepper.reset` reads s_0 (no reward: no action was taken),
:meth:`MachineStepper.step` reads s_{t+1} after an action.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from dirl_cli.predicates import QuantFn
from dirl_cli.rm.machine import LOOP, LOSS, PROGRESS, RewardMachine
from dirl_cli.spec.ast import Atom
from dirl_cli.spec.semantics import quantitative


@dataclass(frozen=True)
class Counterfactual:
    """For every live machine state u (``states``, shape (m,)) and every row of a batch of
    next observations (n rows): the next machine state, reward and end flag, (n, m) each."""

    states: np.ndarray
    next_states: np.ndarray
    rewards: np.ndarray
    done: np.ndarray


@dataclass(frozen=True)
class Experiences:
    """Replay-buffer rows on the product of environment and machine: observations with
    the machine state appended as a one-hot (:meth:`MachineStepper.one_hot`)."""

    obs: np.ndarray  # (rows, d + m)
    actions: np.ndarray  # (rows, a)
    rewards: np.ndarray  # (rows,)
    next_obs: np.ndarray  # (rows, d + m)
    done: np.ndarray  # (rows,) bool: the machine reached its terminal state or the sink


class MachineStepper:
    """Steps many copies of one reward machine at once.

    With at most ``table_atoms`` atoms the transition function is a table indexed by
    (state, letter); with more, each state's guards are matched cube by cube.
    """

    def __init__(
        self, machine: RewardMachine, fns: Mapping[Atom, QuantFn], *, table_atoms: int = 16
    ):
        missing = [a for a in machine.atoms if a not in fns]
        if missing:
            raise KeyError(f"no quantitative function for atom {missing[0]}")
        self.machine = machine
        self._atom_fns = [fns[a] for a in machine.atoms]
        self._weights = np.array([1 << i for i in range(len(machine.atoms))], dtype=np.int64)
        self._ends = np.zeros(machine.n_states, dtype=bool)
        for u in (machine.terminal, machine.sink):
            if u is not None:
                self._ends[u] = True
        self.live_states = np.array(
            [u for u in range(machine.n_states) if not self._ends[u]], dtype=np.int64
        )
        self._table = None
        if len(machine.atoms) <= table_atoms:
            self._table = self._build_table()
        # per state: [(dst, kind code, [(pos atom indices, neg atom indices), ...]), ...]
        self._out = [
            [
                (t.dst, _KIND_CODE[t.kind], [(_indices(c[0]), _indices(c[1])) for c in t.guard])
                for t in machine.outgoing(u)
            ]
            for u in range(machine.n_states)
        ]

    def _build_table(self) -> tuple[np.ndarray, np.ndarray]:
        m = self.machine
        letters = np.arange(1 << len(m.atoms), dtype=np.int64)
        nxt = np.full((m.n_states, len(letters)), -1, dtype=np.int64)
        kind = np.zeros((m.n_states, len(letters)), dtype=np.int8)
        for t in m.transitions:
            fire = np.zeros(len(letters), dtype=bool)
            for pos, neg in t.guard:
                fire |= ((letters & pos) == pos) & ((letters & neg) == 0)
            assert not (fire & (nxt[t.src] >= 0)).any(), f"state {t.src}: overlapping guards"
            nxt[t.src, fire] = t.dst
            kind[t.src, fire] = _KIND_CODE[t.kind]
        assert (nxt >= 0).all(), "the guards of a state do not cover every letter"
        return nxt, kind

    def values(self, obs: np.ndarray) -> dict[Atom, np.ndarray]:
        """The quantitative value of every atom of the machine at each observation (n, d)."""
        obs = np.asarray(obs, dtype=np.float64)
        return {
            a: np.asarray(f(obs), dtype=np.float64)
            for a, f in zip(self.machine.atoms, self._atom_fns, strict=True)
        }

    def labels(self, obs: np.ndarray) -> np.ndarray:
        """(n, k) bool: which of the machine's atoms hold in each observation (value > 0)."""
        return self._labels(self.values(obs), len(obs))

    def _labels(self, values: dict[Atom, np.ndarray], n: int) -> np.ndarray:
        if not values:
            return np.zeros((n, 0), dtype=bool)
        return np.stack([v > 0 for v in values.values()], axis=1)

    def done(self, states: np.ndarray) -> np.ndarray:
        """True where a state is the terminal state or the sink (both absorbing)."""
        return self._ends[np.asarray(states)]

    def reset(self, obs: np.ndarray) -> np.ndarray:
        """Machine states after reading the first observations (n, d)."""
        states = np.full(len(obs), self.machine.initial, dtype=np.int64)
        return self.step_labels(states, self.labels(obs))[0]

    def step_labels(self, states: np.ndarray, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(next states, kind codes) for Boolean labels (n, k); kind code 0 is a loop,
        1 progress, 2 a loss."""
        states = np.asarray(states, dtype=np.int64)
        if self._table is not None:
            letters = labels.astype(np.int64) @ self._weights
            return self._table[0][states, letters], self._table[1][states, letters]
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
                kind[rows[fire]] = k
                todo &= ~fire
            assert not todo.any(), f"state {u}: guards do not cover every letter"
        return nxt, kind

    def step(self, states: np.ndarray, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(next machine states, rewards) after the environment reached ``obs`` (n, d)."""
        n = len(obs)
        values = self.values(obs)
        nxt, kind = self.step_labels(states, self._labels(values, n))
        return nxt, self._rewards(states, nxt, kind, values, n, None)

    def _rewards(
        self,
        states: np.ndarray,
        nxt: np.ndarray,
        kind: np.ndarray,
        values: dict[Atom, np.ndarray],
        n: int,
        row_of: np.ndarray | None,
    ) -> np.ndarray:
        """The reward of each transition states -> nxt of kind ``kind``, whose letter was read
        at observation ``row_of[i]`` (None: i) of the n whose atom ``values`` are given. Each
        loop reward is the target's quantitative value, computed once per target on all n
        observations (elementwise, so each entry is what it is on its row alone)."""
        rewards = np.zeros(len(states), dtype=np.float64)
        rewards[kind == 1] = self.machine.progress_reward
        sink = -1 if self.machine.sink is None else self.machine.sink
        rewards[(kind == 2) & (nxt == sink)] = self.machine.sink_reward
        states = np.asarray(states, dtype=np.int64)
        # a loop pays its state's target; a loss into a live state v pays v's (as v's loop)
        paying = np.where(kind == 0, states, np.where((kind == 2) & (nxt != sink), nxt, -1))
        pay = paying >= 0
        if not pay.any():
            return rewards
        loop = np.zeros((self.machine.n_states, n))  # each paying state's value per observation
        has = np.zeros(self.machine.n_states, dtype=bool)
        done: dict[int, np.ndarray] = {}  # id(target) -> its value on the n observations
        for u in np.unique(paying[pay]):
            target = self.machine.targets[u]
            if target is None:
                continue
            q = done.get(id(target))
            if q is None:
                q = done[id(target)] = quantitative(target, values, n)
            loop[u], has[u] = q, True
        rows = np.flatnonzero(pay & has[np.maximum(paying, 0)])
        rewards[rows] = loop[paying[rows], rows if row_of is None else row_of[rows]]
        return rewards

    def one_hot(self, states: np.ndarray) -> np.ndarray:
        """(n, m) float: column j is 1 where the state is ``live_states[j]``; the terminal
        state and the sink are all zeros (the episode is over there)."""
        states = np.asarray(states, dtype=np.int64)
        return (states[:, None] == self.live_states[None, :]).astype(np.float64)

    def experiences(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        next_obs: np.ndarray,
        cf: Counterfactual | None = None,
    ) -> Experiences:
        """CRM's rows for real steps (s, a, s'), n of them: one per step and live machine
        state u, (s + u, a, r_u(s'), s' + delta(u, L(s')), done), step-major (row
        i * m + j is step i from state ``live_states[j]``); ``cf``: the steps'
        :meth:`counterfactual`, when it was computed already."""
        obs, next_obs = np.asarray(obs, dtype=np.float64), np.asarray(next_obs, dtype=np.float64)
        actions = np.asarray(actions)
        if cf is None:
            cf = self.counterfactual(next_obs)
        n, m = len(obs), len(cf.states)
        here = np.tile(self.one_hot(cf.states), (n, 1))
        there = self.one_hot(cf.next_states.reshape(-1))
        return Experiences(
            obs=np.concatenate([np.repeat(obs, m, axis=0), here], axis=1),
            actions=np.repeat(actions.reshape(n, -1), m, axis=0),
            rewards=cf.rewards.reshape(-1),
            next_obs=np.concatenate([np.repeat(next_obs, m, axis=0), there], axis=1),
            done=cf.done.reshape(-1),
        )

    def counterfactual(self, next_obs: np.ndarray) -> Counterfactual:
        """CRM's counterfactual experiences: every live machine state u, as if the machine
        had been in u when the environment reached ``next_obs`` (n, d). The atoms are
        evaluated once per observation (not once per live state), and column j is what
        :meth:`step` from ``live_states[j]`` gives there."""
        next_obs = np.asarray(next_obs, dtype=np.float64)
        n, m = len(next_obs), len(self.live_states)
        values = self.values(next_obs)
        labels = self._labels(values, n)
        states = np.tile(self.live_states, n)
        row_of = np.repeat(np.arange(n), m)
        if self._table is not None:
            letters = (labels.astype(np.int64) @ self._weights)[row_of]
            nxt, kind = self._table[0][states, letters], self._table[1][states, letters]
        else:
            nxt, kind = self.step_labels(states, labels[row_of])
        rew = self._rewards(states, nxt, kind, values, n, row_of)
        return Counterfactual(
            states=self.live_states.copy(),
            next_states=nxt.reshape(n, m),
            rewards=rew.reshape(n, m),
            done=self.done(nxt).reshape(n, m),
        )


_KIND_CODE = {LOOP: 0, PROGRESS: 1, LOSS: 2}


def _indices(mask: int) -> np.ndarray:
    return np.array([i for i in range(mask.bit_length()) if mask >> i & 1], dtype=np.int64)
