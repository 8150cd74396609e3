"""A reward machine as immutable data: states, guarded transitions, rewards.

The machine reads one *letter* per state of a trajectory: which atoms of the
specification hold there (an atom holds iff its quantitative value is > 0). A letter is
written as a bit mask over :attr:`RewardMachine.atoms` (bit i: atom i holds). Every state
has exactly one transition enabled by each letter (the guards of a state partition the
letters), so the machine is deterministic and complete.

Transitions have one of three kinds, and pay:

* ``loop`` (u -> u): the quantitative value at the new state of the state's *target*
  (:attr:`RewardMachine.targets`: the letters of its progress edges, written as a short
  disjunction, so its value is the max over the next targets of theirs), 0 in the
  terminal state and the sink;
* ``progress`` (u -> v, the letter did useful work: some continuation reaches the
  terminal state from v but not from u): :attr:`RewardMachine.progress_reward`;
* ``loss`` (u -> v, every continuation that works from v already worked from u: the letter
  only removed options, e.g. a lost safety constraint): into the sink,
  :attr:`RewardMachine.sink_reward` (a violation penalty, 0 unless the method sets one:
  :func:`dirl_cli.methods.product.task_machine`); into a live state v, v's loop reward
  (what staying in v would pay), so losing an option is never a bonus over the loops around
  it. Every edge into the sink is a loss.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from dirl_cli.rm.boolean import Cube, cube_holds, dnf_pred
from dirl_cli.spec.ast import Atom, Pred
from dirl_cli.spec.printer import to_text

LOOP, PROGRESS, LOSS = "loop", "progress", "loss"


@dataclass(frozen=True)
class Transition:
    src: int
    dst: int
    guard: tuple[Cube, ...]  # a disjunction of cubes over the machine's atoms
    kind: str  # LOOP, PROGRESS or LOSS


@dataclass(frozen=True)
class RewardMachine:
    """A deterministic, complete reward machine compiled from a SPECTRL specification.

    The terminal state is absorbing and is reached exactly when some prefix of the
    trajectory read so far satisfies the specification; the sink is absorbing and is
    reached exactly when no continuation can satisfy it any more.
    """

    atoms: tuple[Atom, ...]
    n_states: int
    initial: int
    terminal: int | None  # None when no trajectory satisfies the specification
    sink: int | None  # None when every prefix can still be completed
    transitions: tuple[Transition, ...]  # sorted by (src, dst); at most one per pair
    targets: tuple[Pred | None, ...]  # per state: the loop reward's predicate
    distance: tuple[int | None, ...]  # per state: fewest letters to the terminal state
    progress_reward: float = 1.0
    sink_reward: float = 0.0  # paid on every edge into the sink

    def outgoing(self, u: int) -> tuple[Transition, ...]:
        return tuple(t for t in self.transitions if t.src == u)

    def guard_pred(self, t: Transition) -> Pred:
        return dnf_pred(t.guard, self.atoms)

    def role(self, u: int) -> str:
        if u == self.terminal:
            return "terminal"
        if u == self.sink:
            return "sink"
        return "initial" if u == self.initial else ""

    def next_state(self, u: int, letter: int) -> Transition:
        """The transition a letter takes from state ``u`` (one bit per atom)."""
        for t in self.outgoing(u):
            if any(cube_holds(c, letter) for c in t.guard):
                return t
        raise AssertionError(f"state {u} has no transition for letter {letter:b}")

    def run(self, letters: Iterable[int]) -> list[int]:
        """States after each letter, from the initial state (a reference, not a hot loop)."""
        u, out = self.initial, []
        for x in letters:
            u = self.next_state(u, x).dst
            out.append(u)
        return out

    def letter(self, holding: Iterable[Atom]) -> int:
        """The bit mask of a set of atoms that hold (atoms the machine does not read are ignored)."""
        index = {a: i for i, a in enumerate(self.atoms)}
        return sum(1 << index[a] for a in set(holding) if a in index)

    def to_json(self) -> dict:
        return {
            "atoms": [to_text(a) for a in self.atoms],
            "states": [
                {
                    "id": u,
                    "role": self.role(u),
                    "target": None if self.targets[u] is None else to_text(self.targets[u]),
                    "distance": self.distance[u],
                }
                for u in range(self.n_states)
            ],
            "initial": self.initial,
            "terminal": self.terminal,
            "sink": self.sink,
            "progress_reward": self.progress_reward,
            "sink_reward": self.sink_reward,
            "transitions": [
                {
                    "src": t.src,
                    "dst": t.dst,
                    "guard": to_text(self.guard_pred(t)),
                    "kind": t.kind,
                    "reward": self.reward_text(t),
                }
                for t in self.transitions
            ],
        }

    def reward_text(self, t: Transition) -> str:
        if t.kind == PROGRESS:
            return f"{self.progress_reward:g}"
        if t.kind == LOSS and t.dst == self.sink:
            return f"{self.sink_reward:g}"
        target = self.targets[t.dst if t.kind == LOSS else t.src]
        return "0" if target is None else f"q({to_text(target)})"
