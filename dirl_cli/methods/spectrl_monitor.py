"""SPECTRL task monitors (Jothimurugan, Alur, Bastani, NeurIPS 2019), batched, in numpy.

A task monitor is an automaton with real-valued registers. It reads one system state at a
time; each edge ``q -> q'`` has a guard (a real value, enabled when > 0) and a register
update; a final state ``q`` has a reward ``rho_q(v)``. The trace s_0 .. s_t satisfies the
specification iff SOME run of the monitor over s_0 .. s_t ends in a final state with
``rho > 0`` (the monitor is nondeterministic: e.g. ``achieve b`` may stay in its start
state although b holds).

Every guard, update and reward here is the min of some predicate values, some registers and
a constant (:class:`MinExpr`), so one monitor step of a whole batch is a handful of masked
numpy reductions. The compiler follows the SPECTRL paper's construction:

* ``achieve b``: 0 -> 0 true; 0 -> 1 if b, r := b; 1 -> 1 true; final 1 with rho = r.
* ``phi ensuring b``: phi's monitor plus a register m (starts at C); every edge also
  does m := min(m, b); rho := min(rho_phi, m).
* ``phi1 ; phi2``: each final f of phi1 gets a copy of every out-edge of phi2's start
  state, guard min(guard, rho1(f)), which also stores rho1 in a register s; phi2's
  finals, rho = min(rho2, s).
* ``phi1 or phi2``: the start states merged (their true self-loops become one loop that
  does both updates); the finals of both.

Every state has a self-loop with guard "true" (value C/2), so a run never blocks. The
choice among enabled edges is the policy's: it outputs one score per out-edge slot
(:attr:`TaskMonitor.max_out`) and the enabled edge with the best score is taken.
Predicate values are clipped to [-VALUE_FLOOR, C] so that ``true``/``false`` (+-inf)
stay finite in rewards; clipping keeps every sign, so acceptance is unchanged.

Deviation from the reference code: the monitor reads every state, the last included
(:meth:`TaskMonitor.step` is called on s_0 .. s_H); the reference reads s_t before the
action and never the last state, so specs ending in the final room could never be accepted.
The reference's zeroing of the other branch's registers when leaving a merged start state
is not done: no guard or reward of a branch reads the other branch's registers.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from dirl_cli.spec.ast import Achieve, Choice, Ensuring, Pred, Seq, Spec

INF = np.inf
VALUE_FLOOR = 1e6
"""Predicate values below -VALUE_FLOOR are read as -VALUE_FLOOR (``false`` is -inf)."""


@dataclass(frozen=True)
class MinExpr:
    """min(const, pred values at ``preds``, registers at ``regs``); +inf when all are empty."""

    preds: tuple[int, ...] = ()
    regs: tuple[int, ...] = ()
    const: float = INF

    def __and__(self, other: MinExpr) -> MinExpr:
        return MinExpr(
            tuple(dict.fromkeys(self.preds + other.preds)),
            tuple(dict.fromkeys(self.regs + other.regs)),
            min(self.const, other.const),
        )


@dataclass(frozen=True)
class MonitorEdge:
    src: int
    dst: int
    guard: MinExpr
    updates: tuple[tuple[int, MinExpr], ...] = ()  # (register, new value), all from the old v


@dataclass
class _Part:
    init: int
    finals: dict[int, MinExpr]
    edges: list[MonitorEdge]


@dataclass
class _Builder:
    bound: float
    preds: list[Pred] = field(default_factory=list)
    reg_init: list[float] = field(default_factory=list)
    n_states: int = 0

    def state(self) -> int:
        self.n_states += 1
        return self.n_states - 1

    def reg(self, init: float) -> int:
        self.reg_init.append(init)
        return len(self.reg_init) - 1

    def pred(self, p: Pred) -> int:
        if p not in self.preds:
            self.preds.append(p)
        return self.preds.index(p)

    def true(self) -> MinExpr:
        return MinExpr(const=self.bound / 2)

    def compile(self, spec: Spec) -> _Part:
        if isinstance(spec, Achieve):
            q0, q1, r, p = self.state(), self.state(), self.reg(0.0), self.pred(spec.pred)
            b = MinExpr(preds=(p,))
            edges = [
                MonitorEdge(q0, q0, self.true()),
                MonitorEdge(q0, q1, b, ((r, b),)),
                MonitorEdge(q1, q1, self.true()),
            ]
            return _Part(q0, {q1: MinExpr(regs=(r,))}, edges)
        if isinstance(spec, Ensuring):
            part = self.compile(spec.spec)
            m, p = self.reg(self.bound), self.pred(spec.pred)
            upd = (m, MinExpr(preds=(p,), regs=(m,)))
            edges = [MonitorEdge(e.src, e.dst, e.guard, (*e.updates, upd)) for e in part.edges]
            finals = {q: rho & MinExpr(regs=(m,)) for q, rho in part.finals.items()}
            return _Part(part.init, finals, edges)
        if isinstance(spec, Seq):
            first, second = self.compile(spec.first), self.compile(spec.second)
            s = self.reg(0.0)
            copies = [
                MonitorEdge(f, e.dst, e.guard & rho1, (*e.updates, (s, rho1)))
                for f, rho1 in first.finals.items()
                for e in second.edges
                if e.src == second.init
            ]
            finals = {q: rho & MinExpr(regs=(s,)) for q, rho in second.finals.items()}
            return _Part(first.init, finals, first.edges + copies + second.edges)
        if isinstance(spec, Choice):
            left, right = self.compile(spec.left), self.compile(spec.right)
            q0, q1 = left.init, right.init
            both = left.edges + right.edges
            at = [i for i, e in enumerate(both) if e.src == e.dst and e.src in (q0, q1)]
            loops = [both[i] for i in at]
            assert len(loops) == 2 and all(not e.guard.preds and not e.guard.regs for e in loops)
            merged = MonitorEdge(
                q0, q0, loops[0].guard & loops[1].guard, loops[0].updates + loops[1].updates
            )

            def moved(q: int) -> int:
                return q0 if q == q1 else q

            edges = [merged] + [
                MonitorEdge(moved(e.src), moved(e.dst), e.guard, e.updates)
                for i, e in enumerate(both)
                if i not in at
            ]
            return _Part(q0, {**left.finals, **right.finals}, edges)
        raise TypeError(f"not a specification: {spec!r}")


def _tables(exprs: list[MinExpr], n_preds: int) -> tuple[np.ndarray, np.ndarray]:
    """(indices (m, W), const (m,)): expression i is min(const[i], z[:, idx[i]]) with z the
    columns [pred values, registers, +inf]; short expressions are padded with the +inf
    column (index -1)."""
    cols = [list(ex.preds) + [n_preds + r for r in ex.regs] for ex in exprs]
    width = max([1, *map(len, cols)])
    idx = np.full((len(exprs), width), -1, dtype=np.int64)
    for i, c in enumerate(cols):
        idx[i, : len(c)] = c
    return idx, np.array([ex.const for ex in exprs], dtype=np.float64)


def _columns(pv: np.ndarray, v: np.ndarray) -> np.ndarray:
    """z = [pv, v, +inf] (n, P + K + 1)."""
    return np.concatenate([pv, v, np.full((len(pv), 1), INF)], axis=1)


def _eval_shared(idx: np.ndarray, const: np.ndarray, z: np.ndarray) -> np.ndarray:
    """The same m expressions on every row: (n, m). A few column gathers, no reductions
    over tiny axes (numpy's slow case)."""
    out = np.minimum(z[:, idx[:, 0]], const)
    for w in range(1, idx.shape[1]):
        np.minimum(out, z[:, idx[:, w]], out=out)
    return out


def _eval_rows(idx: np.ndarray, const: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Row-specific expressions: idx (n, ..., W), const (n, ...) -> (n, ...)."""
    rows = np.arange(len(z)).reshape((-1,) + (1,) * (idx.ndim - 2))
    out = np.minimum(z[rows, idx[..., 0]], const)
    for w in range(1, idx.shape[-1]):
        np.minimum(out, z[rows, idx[..., w]], out=out)
    return out


class TaskMonitor:
    """A compiled monitor: stepped on batches (q (n,), registers (n, K), pred values (n, P)).

    Attributes: ``preds`` (the predicates whose values :meth:`step` reads, in column
    order), ``n_states``, ``n_regs``, ``edges``, ``finals`` ({state: reward}), ``depth``
    (longest self-loop-free path from the start), ``max_out`` (score slots), ``bound`` (C).
    """

    def __init__(self, spec: Spec, bound: float = 10.0):
        if not bound > 0:
            raise ValueError(f"the local reward bound C must be positive, got {bound}")
        b = _Builder(float(bound))
        part = b.compile(spec)
        used = sorted({e.src for e in part.edges} | {e.dst for e in part.edges})
        ren = {q: i for i, q in enumerate(used)}  # states merged away by `or` leave gaps
        self.spec, self.bound = spec, float(bound)
        self.preds: list[Pred] = b.preds
        self.n_states, self.n_regs = len(used), len(b.reg_init)
        self.init = ren[part.init]
        self.reg_init = np.array(b.reg_init, dtype=np.float64)
        edges = [MonitorEdge(ren[e.src], ren[e.dst], e.guard, e.updates) for e in part.edges]
        Q = self.n_states
        self.depth = np.zeros(Q, dtype=np.int64)
        for _ in range(Q):  # longest paths in a DAG (plus self-loops): Q relaxations
            for e in edges:
                if e.src != e.dst:
                    self.depth[e.dst] = max(self.depth[e.dst], self.depth[e.src] + 1)
        self.max_depth = int(self.depth.max())
        # each state's slots: progress edges first, deepest target first, the loop last, so
        # that equal scores (or none) take the greediest step
        self.edges = sorted(edges, key=lambda e: (e.src, e.src == e.dst, -int(self.depth[e.dst])))
        self.finals = {ren[q]: rho for q, rho in part.finals.items()}
        assert all(not rho.preds for rho in self.finals.values())
        P, K, E = len(self.preds), self.n_regs, len(self.edges)
        self.src = np.array([e.src for e in self.edges])
        self.dst = np.array([e.dst for e in self.edges])
        self.loop = self.src == self.dst
        self._g = _tables([e.guard for e in self.edges], P)
        ups = []
        for e in self.edges:
            new = {k: MinExpr(regs=(k,)) for k in range(K)}  # untouched registers stay
            new.update(dict(e.updates))
            ups.extend(new[k] for k in range(K))
        idx, c = _tables(ups, P)
        self._u = (idx.reshape(E, K, -1), c.reshape(E, K))
        out = [[i for i, e in enumerate(self.edges) if e.src == q] for q in range(Q)]
        self.max_out = max(len(o) for o in out)
        self.out = np.full((Q, self.max_out), -1)
        for q, o in enumerate(out):
            self.out[q, : len(o)] = o
        self.is_final = np.zeros(Q, dtype=bool)
        self.is_final[list(self.finals)] = True
        rho = [self.finals.get(q, MinExpr(const=-INF)) for q in range(Q)]
        self._rho = _tables(rho, P)

    # ------------------------------------------------------------ batched stepping

    def start(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Start states (n,) and registers (n, K) of n runs."""
        return np.full(n, self.init), np.tile(self.reg_init, (n, 1))

    def pred_values(self, fns: Callable[[Pred], Callable], obs: np.ndarray) -> np.ndarray:
        """Clipped values (n, P) of :attr:`preds` on observations (n, d); ``fns(pred)`` is a
        vectorised quantitative function (``dirl_cli.predicates.bind.compile_pred``)."""
        cols = [np.asarray(fns(p)(obs), dtype=np.float64) for p in self.preds]
        pv = np.stack(cols, axis=1) if cols else np.zeros((len(obs), 0))
        return np.clip(pv, -VALUE_FLOOR, self.bound)

    def guards(self, pv: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Guard values (n, E) of every edge; an edge is enabled where its value is > 0."""
        return _eval_shared(*self._g, _columns(pv, v))

    def apply(self, edge: np.ndarray, pv: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Registers (n, K) after taking ``edge`` (n,) on reading the states of ``pv``."""
        if self.n_regs == 0:
            return v.copy()
        idx, c = self._u
        return _eval_rows(idx[edge], c[edge], _columns(pv, v))

    def enabled(self, q: np.ndarray, pv: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(n, E): edge e leaves q and its guard holds."""
        return (self.src[None, :] == q[:, None]) & (self.guards(pv, v) > 0)

    def step(
        self, q: np.ndarray, v: np.ndarray, pv: np.ndarray, scores: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Read one state per run: the enabled out-edge with the best score (n, max_out) is
        taken (ties and ``scores=None``: the first slot, progress edges before the loop).
        Returns (q', v', the edges taken)."""
        n = len(q)
        en = self.enabled(q, pv, v)
        slots = self.out[q]  # (n, D)
        ok = (slots >= 0) & en[np.arange(n)[:, None], np.maximum(slots, 0)]
        s = np.zeros(slots.shape) if scores is None else np.asarray(scores, dtype=np.float64)
        best = np.argmax(np.where(ok, s, -INF), axis=1)
        assert ok[np.arange(n), best].all(), "a monitor state without an enabled edge"
        edge = slots[np.arange(n), best]
        return self.dst[edge], self.apply(edge, pv, v), edge

    def expand(
        self, q: np.ndarray, v: np.ndarray, pv: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every successor of every run (all enabled edges): (q', v', index of the run)."""
        rows, edge = np.nonzero(self.enabled(q, pv, v))
        return self.dst[edge], self.apply(edge, pv[rows], v[rows]), rows

    def final_reward(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """rho_q(v) (n,): -inf outside final states; a run accepts where this is > 0."""
        idx, c = self._rho
        n = len(q)
        # rewards read registers only (offset past the P predicate columns)
        return _eval_rows(idx[q], c[q], _columns(np.zeros((n, len(self.preds))), v))

    def progress(self, q: np.ndarray, v: np.ndarray, pv: np.ndarray) -> np.ndarray:
        """The shaping term of a run in q: max over q's progress edges of the guard value,
        plus C (depth(q) - max depth); -inf where q has no progress edge."""
        g = self.guards(pv, v)
        mine = (self.src[None, :] == q[:, None]) & ~self.loop[None, :]
        best = np.where(mine, g, -INF).max(axis=1)
        return best + self.bound * (self.depth[q] - self.max_depth)


class ShapedReward:
    """SPECTRL's shaped reward of n rollouts (``cum_reward_shaped``), tracked online.

    Call :meth:`observe` on every state s_0 .. s_H with the policy's edge scores. The
    reward of a rollout ending in q_T is rho_{q_T}(v_T) if q_T is final, else
    ``min_reward`` plus the max, over the steps that left the run in q_T, of
    :meth:`TaskMonitor.progress` (the out-guards of q_T on the state just read). It is
    > 0 exactly when the run accepts (progress terms are <= C - C = 0).
    """

    def __init__(self, monitor: TaskMonitor, n: int, min_reward: float = 0.0):
        self.monitor, self.min_reward = monitor, float(min_reward)
        self.q, self.v = monitor.start(n)
        self.best = np.full((n, monitor.n_states), -INF)

    def observe(self, pv: np.ndarray, scores: np.ndarray | None = None) -> None:
        m = self.monitor
        self.q, self.v, _ = m.step(self.q, self.v, pv, scores)
        rows = np.arange(len(self.q))
        h = m.progress(self.q, self.v, pv)
        self.best[rows, self.q] = np.maximum(self.best[rows, self.q], h)

    def accepted(self) -> np.ndarray:
        return self.monitor.final_reward(self.q, self.v) > 0

    def reward(self) -> np.ndarray:
        rows = np.arange(len(self.q))
        fin = self.monitor.is_final[self.q]
        rho = self.monitor.final_reward(self.q, self.v)
        return np.where(fin, rho, self.min_reward + self.best[rows, self.q])
