"""Boolean helpers for reward-machine guards: cofactors, cubes and small DNFs.

A *cube* is a conjunction of literals over a fixed atom order, stored as two bit masks
``(pos, neg)``: bit i of ``pos`` says atom i must hold, bit i of ``neg`` that it must not.
A guard is a tuple of cubes (their disjunction). Two cubes are *compatible* (their
conjunction is satisfiable) iff neither requires an atom the other forbids.
"""

from __future__ import annotations

from collections.abc import Sequence

from dirl_cli.spec.ast import FALSE, TRUE, And, Atom, Const, Not, Or, Pred

Cube = tuple[int, int]  # (pos mask, neg mask)


def cofactor(pred: Pred, atom: Atom, value: bool) -> Pred:
    """``pred`` with ``atom`` replaced by ``value``, constants folded away."""
    if isinstance(pred, Atom):
        return Const(value) if pred == atom else pred
    if isinstance(pred, Const):
        return pred
    if isinstance(pred, Not):
        a = cofactor(pred.arg, atom, value)
        return Const(not a.value) if isinstance(a, Const) else Not(a)
    if isinstance(pred, And | Or):
        left = cofactor(pred.left, atom, value)
        right = cofactor(pred.right, atom, value)
        absorbing = isinstance(pred, Or)  # true absorbs |, false absorbs &
        for x, y in ((left, right), (right, left)):
            if isinstance(x, Const):
                return x if x.value == absorbing else y
        return type(pred)(left, right)
    raise TypeError(f"not a predicate: {pred!r}")


def fold(pred: Pred) -> Pred:
    """``pred`` with its constant subterms folded: a ``Const`` or a formula without one."""
    return cofactor(pred, _NO_ATOM, True)


_NO_ATOM = Atom("\0")  # a name no parsed atom has


def first_atom(pred: Pred) -> Atom | None:
    """The leftmost atom of a predicate, or None for a constant."""
    if isinstance(pred, Atom):
        return pred
    if isinstance(pred, Const):
        return None
    if isinstance(pred, Not):
        return first_atom(pred.arg)
    return first_atom(pred.left) or first_atom(pred.right)


def compatible(c: Cube, d: Cube) -> bool:
    return not (c[0] & d[1]) and not (c[1] & d[0])


def guards_intersect(f: Sequence[Cube], g: Sequence[Cube]) -> bool:
    """The conjunction of two guards (disjunctions of cubes) is satisfiable."""
    return any(compatible(c, d) for c in f for d in g)


def cube_holds(c: Cube, letter: int) -> bool:
    """The cube holds for a letter given as a bit mask of the atoms that hold."""
    return (letter & c[0]) == c[0] and not (letter & c[1])


def covered(c: Cube, cubes: Sequence[Cube]) -> bool:
    """Every letter of cube ``c`` lies in the union of ``cubes``."""
    rel = [d for d in cubes if compatible(c, d)]
    if not rel:
        return False
    if any((d[0] & ~c[0]) == 0 and (d[1] & ~c[1]) == 0 for d in rel):
        return True  # some d has a subset of c's literals
    free = next((d[0] | d[1]) & ~(c[0] | c[1]) for d in rel if (d[0] | d[1]) & ~(c[0] | c[1]))
    bit = free & -free
    return covered((c[0] | bit, c[1]), rel) and covered((c[0], c[1] | bit), rel)


def simplify(cubes: Sequence[Cube]) -> tuple[Cube, ...]:
    """An equivalent, usually much shorter disjunction: every cube loses each literal it
    can lose without leaving the guard (a prime implicant), then cubes the others cover
    are dropped."""
    f = tuple(cubes)
    primes: set[Cube] = set()
    for c in f:
        pos, neg = c
        for bit in _bits(pos | neg):
            wider = (pos & ~bit, neg & ~bit)
            if covered(wider, f):
                pos, neg = wider
        primes.add((pos, neg))
    out = sorted(primes, key=_cube_order)
    for c in sorted(out, key=_cube_order, reverse=True):
        rest = [d for d in out if d != c]
        if rest and covered(c, rest):
            out = rest
    return tuple(out)


def _bits(mask: int) -> list[int]:
    return [1 << i for i in range(mask.bit_length()) if mask >> i & 1]


def _cube_order(c: Cube) -> tuple:
    """Shorter cubes first, then by their atoms in the spec's order, positive first."""
    used = c[0] | c[1]
    return (bin(used).count("1"), [b.bit_length() for b in _bits(used)], -c[0])


def cube_pred(c: Cube, atoms: Sequence[Atom]) -> Pred:
    """A conjunction of literals, positive ones first, in atom order."""
    lits: list[Pred] = [a for i, a in enumerate(atoms) if c[0] >> i & 1]
    lits += [Not(a) for i, a in enumerate(atoms) if c[1] >> i & 1]
    if not lits:
        return TRUE
    out = lits[0]
    for lit in lits[1:]:
        out = And(out, lit)
    return out


def dnf_pred(cubes: Sequence[Cube], atoms: Sequence[Atom]) -> Pred:
    """The disjunction of cubes as a predicate (``false`` for no cube)."""
    if not cubes:
        return FALSE
    out = cube_pred(cubes[0], atoms)
    for c in cubes[1:]:
        out = Or(out, cube_pred(c, atoms))
    return out
