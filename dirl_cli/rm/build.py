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

Both relations (simulation, inclusion) are computed on demand for the pairs a query leads
to, and a branch of the Shannon expansion stops as soon as an accepting state is reached
for every letter left. The work is counted (:data:`MAX_WORK`, :data:`MAX_STATES`,
:data:`MAX_SECONDS`): a specification beyond the budget is an error naming the smallest
part of it the compiler was working on, never a silent hour.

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
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

from dirl_cli.core.errors import DirlError, SpecError
from dirl_cli.rm.boolean import (
    Cube,
    cofactor,
    covered,
    dnf_pred,
    first_atom,
    fold,
    guards_intersect,
    simplify,
)
from dirl_cli.rm.machine import LOOP, LOSS, PROGRESS, RewardMachine, Transition
from dirl_cli.spec.ast import (
    Achieve,
    Atom,
    Choice,
    Const,
    Ensuring,
    Pred,
    Seq,
    Spec,
    atoms,
    conj,
)
from dirl_cli.spec.printer import to_text

MAX_STATES = 4096
"""Subset-construction states before giving up."""
MAX_WORK = 1_000_000
"""Shannon-expansion nodes (letters' cubes) plus relation pairs and transition pairs
examined (measured: docs/benchmarks.md, "Reward-machine compilation under a budget")."""
MAX_SECONDS = 6.0
"""CPU seconds of one compilation: the backstop of the counted bounds."""
MAX_ATOMS = 512
"""Distinct atoms of a specification with a reward machine (cube and cover recursion)."""
TERM = "terminal"  # the subset-construction token of the absorbing accepting state


class _TooLarge(Exception):
    def __init__(self, what: str, states):
        super().__init__(what)
        self.what, self.states = what, states


class _Budget:
    """Counted work and CPU time of one compilation; raises :class:`_TooLarge` naming the
    automaton states it was working on when a bound is crossed."""

    def __init__(self) -> None:
        self.work = 0
        self.deadline = time.process_time() + MAX_SECONDS

    def spend(self, n: int, states) -> None:
        self.work += n
        if self.work > MAX_WORK:
            raise _TooLarge(f"more than {MAX_WORK:,} steps of work", states)
        if self.work % 1024 < n and time.process_time() > self.deadline:
            raise _TooLarge(f"more than {MAX_SECONDS:g} s of CPU", states)


@dataclass
class _Nfa:
    trans: list[list[tuple[Pred, int]]] = field(default_factory=list)
    # the `achieve` whose target each waiting state waits for (None: a done state)
    owner: list[Achieve | None] = field(default_factory=list)
    # the states with a transition into each state
    into: list[set[int]] = field(default_factory=list)

    def new(self, node: Achieve | None) -> int:
        self.trans.append([])
        self.owner.append(node)
        self.into.append(set())
        return len(self.trans) - 1

    def build(self, spec: Spec) -> tuple[list[int], set[int], set[int]]:
        """(states, initial states, accepting states) of ``spec``'s automaton."""
        if isinstance(spec, Achieve):
            w, d = self.new(spec), self.new(None)
            self.trans[w] = [(Const(True), w), (fold(spec.pred), d)]
            self.trans[d] = [(Const(True), d)]
            self.into[w], self.into[d] = {w}, {w, d}
            return [w, d], {w}, {d}
        if isinstance(spec, Ensuring):
            qs, init, acc = self.build(spec.spec)
            for q in qs:
                self.trans[q] = [(fold(conj(g, spec.pred)), t) for g, t in self.trans[q]]
            return qs, init, acc
        if isinstance(spec, Seq):
            q1, i1, f1 = self.build(spec.first)
            q2, i2, f2 = self.build(spec.second)
            # a subtree's states are numbered consecutively, and only they lead into its
            # accepting states until an enclosing operator is built
            lo, hi = q1[0], q1[-1]
            for q in sorted({p for f in f1 for p in self.into[f] if lo <= p <= hi}):
                extra = [(g, i) for g, t in self.trans[q] if t in f1 for i in sorted(i2)]
                self.trans[q] = self.trans[q] + extra
                for i in i2:
                    self.into[i].add(q)
            return q1 + q2, i1, f2
        if isinstance(spec, Choice):
            q1, i1, f1 = self.build(spec.left)
            q2, i2, f2 = self.build(spec.right)
            return q1 + q2, i1 | i2, f1 | f2
        raise TypeError(f"not a specification: {spec!r}")


def _cubes(pred: Pred, index: dict[Atom, int], budget: _Budget, q: int) -> list[Cube]:
    """The letters of a guard as disjoint cubes (Shannon expansion, an explicit stack)."""
    out: list[Cube] = []
    todo = [(fold(pred), 0, 0)]
    while todo:
        g, pos, neg = todo.pop()
        budget.spend(1, (q,))
        if isinstance(g, Const):
            if g.value:
                out.append((pos, neg))
            continue
        atom = first_atom(g)
        bit = 1 << index[atom]
        todo.append((cofactor(g, atom, False), pos, neg | bit))
        todo.append((cofactor(g, atom, True), pos | bit, neg))
    return out


class _Subsets:
    """The subset construction over the automaton's guarded transitions.

    The simulation preorder is computed on demand, for the pairs of states that meet in a
    set, after two exact shortcuts: a state simulated by another one is at least as far
    from acceptance, and every state simulates itself. A pair is first tried by a proof
    that grows only where it must (a later stage of a sequence answers an earlier one's
    letters by its own loop: the pair alone is the proof); failing that, the greatest
    fixpoint over the pairs it leads to decides, not exploring past a pair that fails
    whatever those pairs are. A plain sequence of n steps so examines O(1) pairs per set,
    not the O(n^2) pairs of "a later stage simulates an earlier one"."""

    def __init__(self, nfa: _Nfa, accepting: set[int], atoms_: list[Atom], budget: _Budget):
        self.nfa, self.accepting, self.budget = nfa, accepting, budget
        self.index = {a: i for i, a in enumerate(atoms_)}
        self.cubes = [
            [(_cubes(g, self.index, budget, q), t) for g, t in ts] for q, ts in enumerate(nfa.trans)
        ]
        self.live = self._live()
        # live transitions with satisfiable guards, as cubes
        self.edges = {
            q: [(c, t) for c, t in self.cubes[q] if c and t in self.live] for q in self.live
        }
        self.dist = self._distances()
        self.known: dict[tuple[int, int], bool] = {}

    def _live(self) -> set[int]:
        """States from which an accepting state is reachable along satisfiable guards."""
        preds: dict[int, set[int]] = {q: set() for q in range(len(self.nfa.trans))}
        for q, ts in enumerate(self.cubes):
            for c, t in ts:
                if c:
                    preds[t].add(q)
        live, todo = set(self.accepting), list(self.accepting)
        while todo:
            for p in preds[todo.pop()]:
                if p not in live:
                    live.add(p)
                    todo.append(p)
        return live

    def _distances(self) -> dict[int, int]:
        """Fewest letters from each live state to an accepting one."""
        preds: dict[int, list[int]] = {q: [] for q in self.live}
        for q, ts in self.edges.items():
            for _, t in ts:
                preds[t].append(q)
        dist = {q: 0 for q in self.accepting if q in self.live}
        frontier = list(dist)
        while frontier:
            nxt = []
            for t in frontier:
                for q in preds[t]:
                    if q not in dist:
                        dist[q] = dist[t] + 1
                        nxt.append(q)
            frontier = nxt
        return dist

    def _trivial(self, q: int, r: int) -> bool | None:
        if q == r or r in self.accepting:
            return True
        if q in self.accepting or self.dist[r] > self.dist[q]:
            return False
        return self.known.get((q, r))

    def simulates(self, q: int, r: int) -> bool:
        """r simulates q: r accepting, or q not accepting and every letter of every
        transition q -g-> q2 enabled by a transition r -h-> r2 with r2 simulating q2 (the
        largest such relation; an accepting state simulates everything, as the machine
        stops at the first accepted prefix)."""
        v = self._trivial(q, r)
        if v is not None:
            return v
        options: dict[tuple[int, int], list] = {}  # the proof's, reused by the fixpoint
        proof = self._prove(q, r, options)
        if proof is not None:
            self.known.update(dict.fromkeys(proof, True))
            return True
        return self._fixpoint(q, r, options)

    def _options(self, pair: tuple[int, int], options: dict) -> list:
        """Per transition a -g-> a2 of the pair (a, b): g and the transitions of b that
        may answer it, as (h, None) when b2 is known to simulate a2, else (h, (a2, b2))
        (memoised in ``options``)."""
        if pair in options:
            return options[pair]
        a, b = pair
        self.budget.spend(1 + len(self.edges[a]) * len(self.edges[b]), pair)
        need = []
        for g, a2 in self.edges[a]:
            cands = []
            for h, b2 in self.edges[b]:
                if guards_intersect(g, h):
                    v = self._trivial(a2, b2)
                    if v is not False:
                        cands.append((h, None if v else (a2, b2)))
            need.append((g, cands))
        options[pair] = need
        return need

    @staticmethod
    def _answered(need: list, ok) -> bool:
        """Every transition's letters covered by the answers whose pair ``ok`` accepts."""
        for g, cands in need:
            cover = [c for h, x in cands if x is None or ok(x) for c in h]
            if not all(covered(c, cover) for c in g):
                return False
        return True

    def _prove(self, q: int, r: int, options: dict) -> set | None:
        """A set of pairs holding (q, r) in which every pair's transitions are answered by
        known pairs or pairs of the set (a post-fixpoint, so each of its pairs is in the
        largest relation), growing only where the pairs already in it do not answer; None
        when that search meets a pair it cannot answer (the exact fixpoint decides)."""
        proof, todo = {(q, r)}, [(q, r)]
        while todo:
            need = self._options(todo.pop(), options)
            for g, cands in need:
                cover = [c for h, x in cands if x is None or x in proof for c in h]
                if all(covered(c, cover) for c in g):
                    continue
                new = {x for _, x in cands if x is not None and x not in proof}
                cover = [c for h, _ in cands for c in h]
                if not new or not all(covered(c, cover) for c in g):
                    return None
                proof |= new
                todo.extend(new)
        return proof

    def _fixpoint(self, q: int, r: int, options: dict) -> bool:
        """The exact value of (q, r): the largest relation over the pairs it leads to. A
        pair whose transitions stay unanswered with every open pair counted as simulating
        is false at once, and the pairs it leads to are not explored."""
        conds: dict[tuple[int, int], list] = {}
        users: dict[tuple[int, int], list] = {}
        value: dict[tuple[int, int], bool] = {}
        todo = [(q, r)]
        while todo:
            pair = todo.pop()
            if pair in conds:
                continue
            need = conds[pair] = self._options(pair, options)
            value[pair] = self._answered(need, lambda x: True)
            if not value[pair]:
                continue
            for _, cands in need:
                for _, x in cands:
                    if x is not None:
                        users.setdefault(x, []).append(pair)
                        todo.append(x)
        queue = list(conds)
        while queue:
            pair = queue.pop()
            if value[pair] and not self._answered(conds[pair], value.__getitem__):
                value[pair] = False
                queue.extend(users.get(pair, ()))
        self.known.update(value)
        return value[(q, r)]

    def close(self, qs: set[int]) -> frozenset[int] | str:
        """A set of automaton states, reduced: dead states dropped, and a state dropped
        when another one in the set simulates it (of two that simulate each other, the
        larger index goes). A set with an accepting state is the terminal state."""
        qs = {q for q in qs if q in self.live}
        if qs & self.accepting:
            return TERM
        self.budget.spend(len(qs) ** 2, qs)
        keep = set()
        for q in sorted(qs):
            if not any(
                r != q and self.simulates(q, r) and (r < q or not self.simulates(r, q))
                for r in sorted(qs)
            ):
                keep.add(q)
        return frozenset(keep)

    def successors(self, s: frozenset[int]) -> dict[frozenset[int] | str, list[Cube]]:
        """The letters' cubes out of ``s`` and the reduced set each leads to, by Shannon
        expansion of the guards; a branch where an accepting state is reached for every
        letter left is not split further (it leads to the terminal state whatever they are)."""
        items = [(g, t) for q in sorted(s) for g, t in self.nfa.trans[q] if t in self.live]
        out: dict[frozenset[int] | str, list[Cube]] = {}
        todo = [(items, 0, 0)]
        while todo:
            items, pos, neg = todo.pop()
            self.budget.spend(1 + len(items), s)
            items = [(g, t) for g, t in items if not (isinstance(g, Const) and not g.value)]
            if any(isinstance(g, Const) and t in self.accepting for g, t in items):
                out.setdefault(TERM, []).append((pos, neg))
                continue
            atom = next((first_atom(g) for g, _ in items if not isinstance(g, Const)), None)
            if atom is None:
                out.setdefault(self.close({t for _, t in items}), []).append((pos, neg))
                continue
            bit = 1 << self.index[atom]
            todo.append(([(cofactor(g, atom, False), t) for g, t in items], pos, neg | bit))
            todo.append(([(cofactor(g, atom, True), t) for g, t in items], pos | bit, neg))
        return out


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
                    raise _TooLarge(f"more than {MAX_STATES:,} states before minimisation", s)
                seen.add(t)
                order.append(t)
                todo.append(t)
    return order, trans


class _Inclusion:
    """Residual-language inclusion between the subset states, on demand (a greatest
    fixpoint over the pairs a query leads to), after exact shortcuts: a state whose
    residual lies in another's is at least as far from the terminal state, the sink's
    residual (empty) lies in every one, the terminal state's in none but its own."""

    def __init__(self, states: list, trans: dict, budget: _Budget):
        self.states, self.budget = states, budget
        idx = {s: i for i, s in enumerate(states)}
        self.edges = [[(idx[t], tuple(c)) for t, c in trans[s].items()] for s in states]
        self.term = idx.get(TERM)
        self.sink = idx.get(frozenset())
        self.dist = _state_distances(self.edges, self.term)
        self.known: dict[tuple[int, int], bool] = {}

    def _trivial(self, p: int, q: int) -> bool | None:
        if p == q or q == self.term or p == self.sink:
            return True
        if p == self.term or q == self.sink:
            return False
        dp, dq = self.dist[p], self.dist[q]
        if dq is None or (dp is not None and dq > dp):
            return False
        return self.known.get((p, q))

    def _nfa_states(self, *ps: int) -> set[int]:
        return {q for p in ps if not isinstance(self.states[p], str) for q in self.states[p]}

    def holds(self, p: int, q: int) -> bool:
        """residual(p) is a subset of residual(q)."""
        v = self._trivial(p, q)
        if v is not None:
            return v
        needs: dict[tuple[int, int], list] = {}
        users: dict[tuple[int, int], list] = {}
        todo = [(p, q)]
        while todo:
            pair = todo.pop()
            if pair in needs:
                continue
            a, b = pair
            self.budget.spend(1 + len(self.edges[a]) * len(self.edges[b]), self._nfa_states(a, b))
            need, ok = [], True
            for a2, ca in self.edges[a]:
                for b2, cb in self.edges[b]:
                    if not guards_intersect(ca, cb):
                        continue
                    v = self._trivial(a2, b2)
                    if v is False:
                        ok = False
                    elif v is None:
                        need.append((a2, b2))
                        users.setdefault((a2, b2), []).append(pair)
                        todo.append((a2, b2))
            needs[pair] = need if ok else None
        value = {pair: need is not None for pair, need in needs.items()}
        queue = [pair for pair, v in value.items() if not v]
        while queue:
            for user in users.get(queue.pop(), ()):
                if value[user]:
                    value[user] = False
                    queue.append(user)
        self.known.update(value)
        return value[(p, q)]


def _state_distances(edges: list, term: int | None) -> list[int | None]:
    dist: list[int | None] = [None] * len(edges)
    if term is None:
        return dist
    preds: list[list[int]] = [[] for _ in edges]
    for p, es in enumerate(edges):
        for t, _ in es:
            preds[t].append(p)
    dist[term] = 0
    frontier = [term]
    while frontier:
        nxt = []
        for t in frontier:
            for p in preds[t]:
                if dist[p] is None:
                    dist[p] = dist[t] + 1
                    nxt.append(p)
        frontier = nxt
    return dist


def compile_machine(
    spec: Spec,
    *,
    progress_reward: float = 1.0,
    path: str | Path | None = None,
    source: str | None = None,
) -> RewardMachine:
    """The reward machine of a specification (see the module docstring). A specification
    whose machine would take more than the bounds above to compile is a
    :class:`~dirl_cli.core.errors.SpecError` at the part of it that is too large (``path`` and
    ``source``: the file the spec's positions refer to, and its text)."""
    if not math.isfinite(progress_reward):
        raise ValueError(f"progress_reward must be finite, got {progress_reward}")
    atoms_ = atoms(spec)
    if len(atoms_) > MAX_ATOMS:
        raise _too_large(
            spec, f"more than {MAX_ATOMS} distinct atoms ({len(atoms_)})", path, source
        )
    nfa = _Nfa()
    _, init, accepting = nfa.build(spec)
    budget = _Budget()
    try:
        sub = _Subsets(nfa, accepting, atoms_, budget)
        states, trans = _explore(sub, sub.close(init))
        incl = _Inclusion(states, trans, budget)
        idx = {s: i for i, s in enumerate(states)}
        n = len(states)
        # classes of mutually included states, each named by its first member in BFS order
        rep = [
            next(
                p
                for p in range(q + 1)
                if incl.dist[p] == incl.dist[q] and incl.holds(p, q) and incl.holds(q, p)
            )
            for q in range(n)
        ]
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
                budget.spend(len(grouped[v]), states[p])
                # a step that keeps every way of finishing and adds none is no progress
                kind = LOOP if v == p else (LOSS if incl.holds(v, p) else PROGRESS)
                transitions.append(Transition(new[p], new[v], simplify(grouped[v]), kind))
    except _TooLarge as e:
        states_ = [] if isinstance(e.states, str) else e.states
        waiting = [nfa.owner[q] for q in states_ if nfa.owner[q] is not None]
        raise _too_large(_blame(spec, waiting), e.what, path, source) from None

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


def _blame(spec: Spec, nodes: list[Achieve]) -> Spec:
    """The smallest part of ``spec`` holding every one of ``nodes``, the targets the
    compiler was waiting for when it ran out of budget (the whole spec for none)."""
    if not nodes:
        return spec
    parents: dict[int, Spec | None] = {id(spec): None}
    todo = [spec]
    while todo:
        n = todo.pop()
        for c in _spec_children(n):
            parents[id(c)] = n
            todo.append(c)

    def chain(n) -> list:
        out = [n]
        while parents.get(id(out[-1])) is not None:
            out.append(parents[id(out[-1])])
        return out[::-1]

    common = chain(nodes[0])
    for n in nodes[1:]:
        other = chain(n)
        k = 0
        while k < min(len(common), len(other)) and common[k] is other[k]:
            k += 1
        common = common[:k]
    return common[-1] if common else spec


def _spec_children(n: Spec) -> list[Spec]:
    if isinstance(n, Ensuring):
        return [n.spec]
    if isinstance(n, Seq):
        return [n.first, n.second]
    if isinstance(n, Choice):
        return [n.left, n.right]
    return []


_HINTS = {
    Choice: "split the choice into separate tasks",
    Seq: "split the sequence into shorter tasks",
    Ensuring: "use fewer or simpler constraints",
    Achieve: "use a simpler predicate",
}


def _too_large(part: Spec, what: str, path, source) -> DirlError:
    text = to_text(part)
    if len(text) > 48:
        text = text[:44].rstrip() + " ..."
    where = "" if path is not None or part.line is None else f" at line {part.line} col {part.col}"
    message = (
        f"`{text}`{where}: its reward machine would need {what} to compile (the limit);"
        f" use --method dirl (it needs no reward machine), or {_HINTS[type(part)]}"
    )
    if path is None:
        return DirlError(message)
    return SpecError(message, path=path, line=part.line, col=part.col, source=source)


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
    preds: list[list[int]] = [[] for _ in range(n)]
    for t in transitions:
        preds[t.dst].append(t.src)
    dist[terminal] = 0
    frontier = [terminal]
    while frontier:
        nxt = []
        for v in frontier:
            for u in preds[v]:
                if dist[u] is None:
                    dist[u] = dist[v] + 1  # type: ignore[operator]
                    nxt.append(u)
        frontier = nxt
    return tuple(dist)
