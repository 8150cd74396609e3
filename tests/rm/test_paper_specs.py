"""The machines of the paper's tasks, and the reference code's hand-written ones.

The hand-written machines are compared on the letters a rooms trajectory can produce: at
most one centre box at a time (the boxes are disjoint), every ``avoid`` true except the
one of the box the agent is in. Over those letters the compiled machine accepts exactly
what the hand-written one accepts once its quirk (e) is fixed: the obstacle is avoided in
the branch the spec puts it on, and nowhere else.
"""

from pathlib import Path

import numpy as np
import pytest

from dirl_cli.rm import LOSS, PROGRESS, compile_machine
from dirl_cli.spec import parse_predicate
from dirl_cli.spec.ast import Atom, atoms
from dirl_cli.spec.semantics import holds
from dirl_cli.task.config import load_task

SPECS = Path(__file__).resolve().parents[2] / "specs"

# the reference code's labels: room centre boxes (rooms16) and the obstacles x, y
ROOM = {
    "a": (2, 0), "b": (0, 2), "c": (2, 2), "d": (2, 1), "e": (3, 2), "f": (3, 1), "g": (1, 1),
    "h": (3, 3), "i": (1, 3), "j": (0, 3), "k": (0, 1), "o": (0, 0), "x": (1, 0), "y": (2, 3),
}  # fmt: skip


def machine(path):
    return compile_machine(load_task(SPECS / path).spec)


def same_function(pred_text, target):
    """A predicate and a machine target agree on every valuation of their atoms."""
    want = parse_predicate(pred_text)
    if target is None:
        return False
    both = list(dict.fromkeys(atoms(want) + atoms(target)))
    for bits in range(1 << len(both)):
        tr = {a: np.array([bool(bits >> i & 1)]) for i, a in enumerate(both)}
        if holds(want, tr, 1)[0] != holds(target, tr, 1)[0]:
            return False
    return True


def rooms_letter(m, name):
    """The machine's letter when the agent is in the box ``name`` (None: in no box)."""
    room = ROOM.get(name)
    bits = 0
    for i, a in enumerate(m.atoms):
        inside = room is not None and a.args == room
        if (a.name == "reach" and inside) or (a.name == "avoid" and not inside):
            bits |= 1 << i
    return bits


def hand_accepts_same(m, hand, terminal, names, depth):
    """The compiled machine and a hand-written one (state -> {label: next}, other labels
    loop) reach their terminal states on the same words of ``names`` up to ``depth``."""
    frontier = {(m.initial, 0)}
    for _ in range(depth):
        nxt = set()
        for u, h in frontier:
            for name in [*names, None]:
                u2 = m.next_state(u, rooms_letter(m, name)).dst
                h2 = hand.get(h, {}).get(name, h)
                if (u2 == m.terminal) != (h2 == terminal):
                    return False
                nxt.add((u2, h2))
        frontier = nxt
    return True


M5 = {0: {"a": 1, "b": 2, "x": 4}, 1: {"c": 3}, 2: {"c": 3}}
M5_FIXED = {0: {"a": 1, "b": 2, "x": 5}, 1: {"c": 3}, 2: {"c": 3}, 5: {"b": 2}}

RM5 = {
    0: {"a": 1, "b": 2, "x": 13}, 1: {"c": 3}, 2: {"c": 3}, 3: {"e": 4, "d": 5},
    4: {"f": 6}, 5: {"f": 6}, 6: {"g": 7, "h": 8}, 7: {"i": 9}, 8: {"i": 9, "y": 13},
    9: {"g": 10, "j": 11}, 10: {"k": 12}, 11: {"k": 12},
}  # fmt: skip
# the spec: x only hurts the (2, 0) branch; avoid(2, 3) guards the (1, 3) part after
# either of (1, 1) and (3, 3), and hitting (2, 3) only restarts that part's window
RM5_FIXED = {**RM5, 0: {"a": 1, "b": 2, "x": 14}, 14: {"b": 2}, 7: {"i": 9}, 8: {"i": 9}}


def test_rooms9_phi5_is_m5_with_quirk_e_fixed():
    m = machine("rooms9/phi5.yaml")
    names = ["a", "b", "c", "x", "o"]
    assert hand_accepts_same(m, M5_FIXED, 3, names, depth=6)
    assert not hand_accepts_same(m, M5, 3, names, depth=6)  # x, b, c: m5 has gone to its sink
    assert m.n_states == 4 and m.sink is None  # m5's states 1 and 2 are equivalent: merged


def test_rooms16_phi5_is_rm5_with_quirk_e_fixed():
    m = machine("rooms16-open/phi5.yaml")
    names = list("abcdefghijkxy")
    assert hand_accepts_same(m, RM5_FIXED, 12, names, depth=9)
    assert not hand_accepts_same(m, RM5, 12, names, depth=9)
    # rm5 has 14 states; merging its equivalent pairs (1, 2), (4, 5), (7, 8), (10, 11)
    # and dropping the sink (no lost safety is fatal in this spec) leaves 9, plus the
    # state that waits for (0, 2) alone after the obstacle
    assert m.n_states == 10 and m.sink is None


def chain_targets(m):
    return [m.targets[u] for u in range(m.n_states)]


ROOMS9 = {
    "phi1": (["reach(2, 0)", "reach(0, 0)"], False),
    "phi2": (["reach(2, 0) | reach(0, 2)"], False),
    "phi3": (["reach(2, 0) | reach(0, 2)", "reach(2, 2)"], False),
    "phi4": (["reach(2, 0) & avoid(1, 0)"], True),
    "phi5": (["reach(0, 2) | reach(2, 0) & avoid(1, 0)", "reach(2, 2)", "reach(0, 2)"], False),
}


@pytest.mark.parametrize("name", sorted(ROOMS9))
def test_rooms9_shapes(name):
    m = machine(f"rooms9/{name}.yaml")
    targets, has_sink = ROOMS9[name]
    live = [u for u in range(m.n_states) if u not in (m.terminal, m.sink)]
    assert len(live) == len(targets)
    for u, text in zip(live, targets, strict=True):
        assert same_function(text, m.targets[u]), (u, text)
    assert (m.sink is not None) == has_sink
    if has_sink:
        (t,) = [t for t in m.transitions if t.dst == m.sink and t.src != m.sink]
        assert t.kind == LOSS and same_function("!avoid(1, 0)", m.guard_pred(t))


RM5_TARGETS = [
    "reach(0, 2) | reach(2, 0) & avoid(1, 0)",
    "reach(2, 2)",
    "reach(0, 2)",
    "reach(2, 1) | reach(3, 2)",
    "reach(3, 1)",
    "reach(1, 1) | reach(3, 3)",
    "reach(1, 3) & avoid(2, 3)",
    "reach(1, 1) | reach(0, 3)",
    "reach(0, 1)",
]


@pytest.mark.parametrize("layout", ["rooms16-open", "rooms16-blocked"])
@pytest.mark.parametrize("k", [1, 2, 3, 4, 5])
def test_rooms16_machines_are_prefixes_of_rm5(layout, k):
    m = machine(f"{layout}/phi{k}.yaml")
    live = [u for u in range(m.n_states) if u not in (m.terminal, m.sink)]
    # phi1 ends at the first choice: its only other state waits for (0, 2) after the obstacle
    want = [RM5_TARGETS[0], RM5_TARGETS[2]] if k == 1 else RM5_TARGETS[: 2 * k - 1]
    assert len(live) == len(want)
    for u, text in zip(live, want, strict=True):
        assert same_function(text, m.targets[u]), (k, u, text)
    assert m.sink is None and m.distance[m.initial] == [1, 2, 4, 6, 8][k - 1]  # d of §0


@pytest.mark.parametrize("name", ["pick-and-place", "pick-and-place-static"])
def test_fetch_chains(name):
    m = machine(f"fetch/{name}.yaml")
    assert m.n_states == 5 and m.sink is None and m.distance[m.initial] == 4
    for u in range(4):
        (t,) = [t for t in m.outgoing(u) if t.kind == PROGRESS]
        assert t.dst == u + 1


def test_fetch_choice_waits_for_both_corners_when_both_are_above():
    m = machine("fetch/pick-and-place-choice.yaml")
    assert m.n_states == 8 and m.sink is None and m.distance[m.initial] == 5
    above1, above2 = (Atom("ObjAt", (f"above_corner{i}",)) for i in (1, 2))
    both = m.next_state(3, m.letter([above1, above2])).dst
    assert same_function("ObjAt(corner1) | ObjAt(corner2)", m.targets[both])
    one = m.next_state(3, m.letter([above1])).dst
    assert same_function("ObjAt(corner1) | ObjAt(above_corner2) & !ObjAt(corner1)", m.targets[one])


def test_hand_letters_cover_the_rooms_atoms():
    m = machine("rooms16-open/phi5.yaml")
    assert {a.args for a in m.atoms} <= set(ROOM.values())
    assert all(a.name in ("reach", "avoid") for a in m.atoms)
