"""Graphviz DOT view of a reward machine.

States are circles named ``q<i>`` with their loop target as an outside label; the terminal
state is a double circle, the sink a grey box. Every transition is labelled
``guard / reward``: progress edges are bold, losses dashed.
"""

from __future__ import annotations

from dirl_cli.graph.dot import _q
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
    lines = [
        f"digraph {_q(name)} {{",
        "  rankdir=LR;",
        '  node [shape=circle, fontname="Helvetica"];',
        '  edge [fontname="Helvetica", fontsize=10];',
        "  start [shape=point, style=invis];",
    ]
    for u in range(m.n_states):
        attrs = [f"label={_q(f'q{u}')}", f"xlabel={_q(state_note(m, u))}"]
        if u == m.terminal:
            attrs.insert(0, "shape=doublecircle")
        elif u == m.sink:
            attrs = ["shape=box", "style=filled", "fillcolor=lightgrey", f"label={_q(f'q{u} sink')}"]
            attrs.append(f"xlabel={_q(state_note(m, u))}")
        lines.append(f"  q{u} [{', '.join(attrs)}];")
    lines.append(f"  start -> q{m.initial};")
    for t in m.transitions:
        label = f"{to_text(m.guard_pred(t))} / {m.reward_text(t)}"
        attrs = [f"label={_q(label)}"]
        if t.kind == PROGRESS:
            attrs.append("style=bold")
        elif t.kind == LOSS:
            attrs += ["style=dashed", "color=grey40"]
        lines.append(f"  q{t.src} -> q{t.dst} [{', '.join(attrs)}];")
    lines.append("}")
    return "\n".join(lines) + "\n"
