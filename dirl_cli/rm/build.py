"""Specification -> reward machine: the minimal deterministic automaton of the spec.

A trajectory is judged by its prefixes (paper, Section 2: a rollout satisfies phi when some
prefix zeta_{0:t} does), so the machine recognises L(phi) . Sigma*, letters being the
valuations of the spec's atoms. It is built in three steps:

1. **A nondeterministic automaton** with guarded transitions, by structural recursion.
   ``achieve b``: a waiting state W (loop ``true``) and a done state D (W -b-> D, D loops
   ``true``), D accepting. ``phi ensuring b``: conjoin b to every guard of phi's automaton,
   so every letter read inside phi satisfies b. ``phi1 ; phi2``: every transition into an
   accepting state of phi1 also enters phi2's initial states, so phi2 reads from the next
   letter on (zeta_{k+1:j}), at whichever k phi1 may end: with ``ensuring`` a later end can
   matter, and the done states keep that choice open. ``phi1 or phi2``: the union, both
   started.
2. **Subset construction**, symbolically: from a set of automaton states, Shannon
   expansion of the guards over the atoms gives the letters' cubes and their successor
   sets. States that cannot reach acceptance are dropped (so the empty set is the sink), a
   state is dropped when another state of the set simulates it (it accepts nothing the
   other does not: a waiting state beside its own done state, an earlier stage beside a
   later one), and every set holding an accepting state is the single absorbing terminal
   state. Neither reduction changes the set's residual language.
3. **Minimisation** by residual-language inclusion (a greatest fixpoint over state pairs),
   which also classifies edges: u -x-> v is *progress* when v's residual is not contained
   in u's (the letter x did useful work), a *loss* otherwise.

Because the result is the minimal automaton of the language, the deterministic choices the
spec leaves open are decided by the semantics, not by a convention: when two targets hold at
once, every branch that completes moves on (the state is the union); when a target is met
while its safety constraint fails, the branch does not complete; ``ensuring`` over a sequence
constrains every letter up to the end of the sequence; ``or`` of sequences with a shared
first target moves to one state that waits for both continuations. Equivalent states merge:
one terminal state, at most one sink.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from dirl_cli.errors import DirlError
from dirl_cli.rm.boolean import (
    Cube,
    cofactor,
    dnf_pred,
    first_atom,
    fold,
    guards_intersect,
    satisfiable,
    simplify,
)
from dirl_cli.rm.machine import LOOP, LOSS, PROGRESS, RewardMachine, Transition
from dirl_cli.spec.ast import (
    Achieve,
    And,
    Atom,
    Choice,
    Const,
    Ensuring,
    Not,
    Or,
    Pred,
    Seq,
    Spec,
    atoms,
    conj,
)

MAX_STATES = 4096  # subset-construction states before giving up
TERM = "terminal"  # the subset-construction token of the absorbing accepting state


@dataclass
class _Nfa:
    trans: list[list[tuple[Pred, int]]] = field(default_factory=list)

    def new(self) -> int:
        self.trans.append([])
        return len(self.trans) - 1

    def build(self, spec: Spec) -> tuple[list[int], set[int], set[int]]:
        """(states, initial states, accepting states) of ``spec``'s automaton."""
        if isinstance(spec, Achieve):
            w, d = self.new(), self.new()
            self.trans[w] = [(Const(True), w), (fold(spec.pred), d)]
            self.trans[d] = [(Const(True), d)]
            return [w, d], {w}, {d}
        if isinstance(spec, Ensuring):
            qs, init, acc = self.build(spec.spec)
            for q in qs:
                self.trans[q] = [(fold(conj(g, spec.pred)), t) for g, t in self.trans[q]]
            return qs, init, acc
        if isinstance(spec, Seq):
            q1, i1, f1 = self.build(spec.first)
            q2, i2, f2 = self.build(spec.second)
            for q in q1:
                extra = [(g, i) for g, t in self.trans[q] if t in f1 for i in sorted(i2)]
                self.trans[q] = self.trans[q] + extra
            return q1 + q2, i1, f2
        if isinstance(spec, Choice):
            q1, i1, f1 = self.build(spec.left)
            q2, i2, f2 = self.build(spec.right)
            return q1 + q2, i1 | i2, f1 | f2
        raise TypeError(f"not a specification: {spec!r}")


def _live(nfa: _Nfa, accepting: set[int]) -> set[int]:
    """States from which an accepting state is reachable along satisfiable guards."""
    preds: dict[int, set[int]] = {q: set() for q in range(len(nfa.trans))}
    for q, ts in enumerate(nfa.trans):
        for g, t in ts:
            if satisfiable(g):
                preds[t].add(q)
    live, todo = set(accepting), list(accepting)
    while todo:
        for p in preds[todo.pop()]:
            if p not in live:
                live.add(p)
                todo.append(p)
    return live


def _simulation(nfa: _Nfa, accepting: set[int], live: set[int]) -> set[tuple[int, int]]:
    """Pairs (q, r) of live states where r simulates q, so r accepts every word q accepts.

    The largest relation with: r accepting, or q not accepting and every letter of every
    transition q -g-> q2 enabled by some transition r -h-> r2 with (q2, r2) related. An
    accepting state simulates everything: the machine stops at the first accepted prefix.
    """
    qs = sorted(live)
    rel = {(q, r) for q in qs for r in qs if r in accepting or q not in accepting}
    trans = {q: [(g, t) for g, t in nfa.trans[q] if t in live] for q in qs}
    changed = True
    while changed:
        changed = False
        for q, r in sorted(rel):
            if q == r or r in accepting:
                continue
            for g, q2 in trans[q]:
                cover = [h for h, r2 in trans[r] if (q2, r2) in rel]
                if not cover or satisfiable(And(g, Not(_disjunction(cover)))):
                    rel.discard((q, r))
                    changed = True
                    break
    return rel


def _disjunction(preds: list[Pred]) -> Pred:
    out = preds[0]
    for p in preds[1:]:
        out = Or(out, p)
    return out


class _Subsets:
    """The subset construction over the automaton's guarded transitions."""

    def __init__(self, nfa: _Nfa, accepting: set[int], atoms_: list[Atom]):
        self.nfa, self.accepting = nfa, accepting
        self.live = _live(nfa, accepting)
        self.sim = _simulation(nfa, accepting, self.live)
        self.index = {a: i for i, a in enumerate(atoms_)}

    def close(self, qs: set[int]) -> frozenset[int] | str:
        """A set of automaton states, reduced: dead states dropped, and a state dropped
        when another one in the set simulates it (of two that simulate each other, the
        larger index goes). A set with an accepting state is the terminal state."""
        qs = {q for q in qs if q in self.live}
        if qs & self.accepting:
            return TERM
        keep = set()
        for q in qs:
            if not any(
                r != q and (q, r) in self.sim and ((r, q) not in self.sim or r < q) for r in qs
            ):
                keep.add(q)
        return frozenset(keep)

    def successors(self, s: frozenset[int]) -> dict[frozenset[int] | str, list[Cube]]:
        items = [(g, t) for q in sorted(s) for g, t in self.nfa.trans[q] if t in self.live]
        out: dict[frozenset[int] | str, list[Cube]] = {}
        self._split(items, 0, 0, out)
        return out

    def _split(self, items, pos: int, neg: int, out) -> None:
        items = [(g, t) for g, t in items if not (isinstance(g, Const) and not g.value)]
        atom = next((first_atom(g) for g, _ in items if not isinstance(g, Const)), None)
        if atom is None:
            out.setdefault(self.close({t for _, t in items}), []).append((pos, neg))
            return
        bit = 1 << self.index[atom]
        self._split([(cofactor(g, atom, True), t) for g, t in items], pos | bit, neg, out)
        self._split([(cofactor(g, atom, False), t) for g, t in items], pos, neg | bit, out)


def _explore(sub: _Subsets, start) -> tuple[list, dict]:
    """Reachable subset states in BFS order and their transitions {dst: cubes}."""
    order, trans = [start], {}
    seen, todo = {start}, deque([start])
    while todo:
        s = todo.popleft()
        if s == TERM or s == frozenset():
            trans[s] = {s: [(0, 0)]}
            continue
        trans[s] = sub.successors(s)
        for t in trans[s]:
            if t not in seen:
                if len(seen) >= MAX_STATES:
                    raise DirlError(
                        f"the specification's reward machine needs more than {MAX_STATES} states"
                        " before minimisation; it is too large to compile"
                    )
                seen.add(t)
                order.append(t)
                todo.append(t)
    return order, trans


def _inclusion(states: list, trans: dict) -> set[tuple[int, int]]:
    """Pairs (p, q) of state indices with residual(p) a subset of residual(q)."""
    idx = {s: i for i, s in enumerate(states)}
    edges = [[(idx[t], tuple(c)) for t, c in trans[s].items()] for s in states]
    term = idx.get(TERM)
    n = len(states)
    rel = {(p, q) for p in range(n) for q in range(n) if not (p == term and q != term)}
    changed = True
    while changed:
        changed = False
        for p, q in sorted(rel):
            if p == q or q == term:
                continue
            for p2, cp in edges[p]:
                if any(
                    (p2, q2) not in rel and guards_intersect(cp, cq) for q2, cq in edges[q]
                ):
                    rel.discard((p, q))
                    changed = True
                    break
    return rel


def compile_machine(spec: Spec, *, progress_reward: float = 1.0) -> RewardMachine:
    """The reward machine of a specification (see the module docstring)."""
    if not math.isfinite(progress_reward):
        raise ValueError(f"progress_reward must be finite, got {progress_reward}")
    atoms_ = atoms(spec)
    nfa = _Nfa()
    _, init, accepting = nfa.build(spec)
    sub = _Subsets(nfa, accepting, atoms_)
    states, trans = _explore(sub, sub.close(init))
    rel = _inclusion(states, trans)
    idx = {s: i for i, s in enumerate(states)}

    # classes of mutually included states, each named by its first member in BFS order
    n = len(states)
    rep = [next(p for p in range(q + 1) if (p, q) in rel and (q, p) in rel) for q in range(n)]
    term = rep[idx[TERM]] if TERM in idx else None
    # the sink: the empty set of automaton states, the only state with an empty residual
    sink = rep[idx[frozenset()]] if frozenset() in idx else None
    # numbered: the initial state and the others in BFS order, then terminal, then sink
    order = [p for p in range(n) if rep[p] == p and p not in (term, sink)]
    order += [p for p in (term, sink) if p is not None]
    new = {p: i for i, p in enumerate(order)}

    transitions: list[Transition] = []
    for p in order:
        grouped: dict[int, list[Cube]] = {}
        for t, cubes in trans[states[p]].items():
            grouped.setdefault(rep[idx[t]], []).extend(cubes)
        for v in sorted(grouped, key=new.__getitem__):
            # a step that keeps every way of finishing and adds none is no progress
            kind = LOOP if v == p else (LOSS if (v, p) in rel else PROGRESS)
            transitions.append(Transition(new[p], new[v], simplify(grouped[v]), kind))

    return RewardMachine(
        atoms=tuple(atoms_),
        n_states=len(order),
        initial=new[rep[0]],
        terminal=None if term is None else new[term],
        sink=None if sink is None else new[sink],
        transitions=tuple(transitions),
        targets=_targets(len(order), transitions, atoms_),
        distance=_distances(len(order), transitions, None if term is None else new[term]),
        progress_reward=float(progress_reward),
    )


def _targets(n: int, transitions: list[Transition], atoms_: list[Atom]) -> tuple:
    """Per state, the letters of its progress edges as one short disjunction (None without
    any): its quantitative value is the max over the next targets of their values."""
    out: list[Pred | None] = []
    for u in range(n):
        cubes = [c for t in transitions if t.src == u and t.kind == PROGRESS for c in t.guard]
        out.append(dnf_pred(simplify(cubes), atoms_) if cubes else None)
    return tuple(out)


def _distances(n: int, transitions: list[Transition], terminal: int | None) -> tuple:
    dist: list[int | None] = [None] * n
    if terminal is None:
        return tuple(dist)
    dist[terminal] = 0
    frontier = [terminal]
    while frontier:
        nxt = []
        for t in transitions:
            if t.dst in frontier and dist[t.src] is None:
                dist[t.src] = dist[t.dst] + 1  # type: ignore[operator]
                nxt.append(t.src)
        frontier = nxt
    return tuple(dist)
