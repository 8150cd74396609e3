"""Bounds on predicate aliases (``predicates: {p1: "p0 & p0", ...}`` in a task file).

An alias may name other aliases, so a few lines can describe an exponentially large
predicate (``p_i: p_{i-1} & p_{i-1}``) or an arbitrarily deep one (a chain of 500 aliases).
:func:`check_alias_budget` measures every alias fully expanded, without expanding it and
without recursion, and refuses cycles, predicates of more than :data:`MAX_NODES` nodes and
nesting deeper than :data:`MAX_DEPTH`, before anything is expanded.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator
from typing import Any

from dirl_cli.core.limits import SPEC_MAX_DEPTH as MAX_DEPTH
from dirl_cli.core.limits import SPEC_MAX_NODES as MAX_NODES
from dirl_cli.spec.ast import Atom


def _children(node: Any) -> Iterator[Any]:
    for f in dataclasses.fields(node):
        v = getattr(node, f.name)
        if dataclasses.is_dataclass(v) and not isinstance(v, type):
            yield v


def _measure(ast: Any, aliases: dict[str, Any]) -> tuple[int, int, list[tuple[int, str]]]:
    """(own nodes, own depth, [(depth of the atom, alias it names)]) of one AST."""
    nodes, depth, refs = 0, 0, []
    stack = [(ast, 1)]
    while stack:
        n, d = stack.pop()
        if isinstance(n, Atom) and not n.args and n.name in aliases:
            refs.append((d, n.name))
            continue
        nodes += 1
        depth = max(depth, d)
        stack.extend((c, d + 1) for c in _children(n))
    return nodes, depth, refs


def check_alias_budget(
    spec: Any, aliases: dict[str, Any], error: Callable[..., Exception]
) -> list[str]:
    """The aliases in an order where each comes after those it names; raises
    ``error(message, name)`` (``name`` an alias, or None for the spec) for a cycle or an
    alias (or the spec) that expands beyond the bounds."""
    local = {name: _measure(ast, aliases) for name, ast in aliases.items()}
    done: dict[str, tuple[int, int]] = {}

    def total(name: str | None, own: tuple[int, int, list]) -> tuple[int, int]:
        nodes, depth, refs = own
        size = nodes + sum(done[r][0] for _, r in refs)
        deep = max([depth] + [d - 1 + done[r][1] for d, r in refs])
        what = f"predicate alias `{name}`" if name else "the specification"
        if size > MAX_NODES:
            raise error(
                f"{what} expands to more than {MAX_NODES:,} predicate nodes "
                "(aliases that name each other multiply)",
                name,
            )
        if deep > MAX_DEPTH:
            raise error(
                f"{what} nests {deep} levels deep once its aliases are expanded "
                f"(at most {MAX_DEPTH})",
                name,
            )
        return size, deep

    for root in aliases:
        if root in done:
            continue
        path, its = [root], [iter(local[root][2])]
        while path:
            ref = next(its[-1], None)
            if ref is None:
                name = path.pop()
                its.pop()
                done[name] = total(name, local[name])
                continue
            r = ref[1]
            if r in done:
                continue
            if r in path:
                chain = " -> ".join([*path[path.index(r) :], r])
                raise error(f"predicate alias `{r}` refers to itself ({chain})", r)
            path.append(r)
            its.append(iter(local[r][2]))
    total(None, _measure(spec, aliases))
    return list(done)  # insertion order is post-order: every alias after those it names
