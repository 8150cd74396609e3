"""A deliberately naive reference of the paper's Section 2 semantics, straight from the
definitions (memoised recursion over sub-trajectories), used to check the real monitor."""

from __future__ import annotations

from functools import cache

from dirl_cli.spec.ast import Achieve, And, Atom, Choice, Const, Ensuring, Not, Or, Seq


def pred_at(p, trace, k) -> bool:
    if isinstance(p, Atom):
        return bool(trace[p][k])
    if isinstance(p, Const):
        return p.value
    if isinstance(p, Not):
        return not pred_at(p.arg, trace, k)
    if isinstance(p, And):
        return pred_at(p.left, trace, k) and pred_at(p.right, trace, k)
    if isinstance(p, Or):
        return pred_at(p.left, trace, k) or pred_at(p.right, trace, k)
    raise TypeError(p)


def sat(spec, trace, i: int, t: int) -> bool:
    """zeta_{i:t} |= spec, by the definitions of the paper."""

    @cache
    def go(node, i, t):
        if isinstance(node, Achieve):
            return any(pred_at(node.pred, trace, k) for k in range(i, t + 1))
        if isinstance(node, Ensuring):
            return go(node.spec, i, t) and all(
                pred_at(node.pred, trace, k) for k in range(i, t + 1)
            )
        if isinstance(node, Seq):
            return any(go(node.first, i, k) and go(node.second, k + 1, t) for k in range(i, t))
        if isinstance(node, Choice):
            return go(node.left, i, t) or go(node.right, i, t)
        raise TypeError(node)

    return go(spec, i, t)
