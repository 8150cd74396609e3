"""Graphviz DOT view of a reward machine.

States are circles named ``q<i>`` with their loop target as an outside label; the terminal
state is a double circle, the sink a grey box. Every transition is labelled
``guard / reward``: progress edges are bold, losses dashed.
"""

from __future__ import annotations

from dirl_cli.graph.dot import preamble, quote
from dirl_cli.rm.machine import LOSS, PROGRESS, RewardMachine
from dirl_cli.spec.printer import to_text


def state_note(m: RewardMachine, u: int) -> str:
    """What the state waits for, in words."""
    if u == m.sink:
        return "lost: no continuation satisfies the spec"
    if u == m.terminal:
        return "done: the spec is satisfied"
    target = m.targets[u]
    return "next: " + (to_text(target) if target is not None else "-")


def to_dot(m: RewardMachine, *, name: str = "reward machine") -> str:
    lines = preamble(name)
    for u in range(m.n_states):
        attrs = [f"label={quote(f'q{u}')}", f"xlabel={quote(state_note(m, u))}"]
        if u == m.terminal:
            attrs.insert(0, "shape=doublecircle")
        elif u == m.sink:
            attrs = [
                "shape=box",
                "style=filled",
                "fillcolor=lightgrey",
                f"label={quote(f'q{u} sink')}",
            ]
            attrs.append(f"xlabel={quote(state_note(m, u))}")
        lines.append(f"  q{u} [{', '.join(attrs)}];")
    lines.append(f"  start -> q{m.initial};")
    for t in m.transitions:
        label = f"{to_text(m.guard_pred(t))} / {m.reward_text(t)}"
        attrs = [f"label={quote(label)}"]
        if t.kind == PROGRESS:
            attrs.append("style=bold")
        elif t.kind == LOSS:
            attrs += ["style=dashed", "color=grey40"]
        lines.append(f"  q{t.src} -> q{t.dst} [{', '.join(attrs)}];")
    lines.append("}")
    return "\n".join(lines) + "\n"
