"""Hypothesis strategies shared by the tests: random predicates, specifications, traces."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from dirl_cli.spec.ast import Achieve, And, Atom, Choice, Const, Ensuring, Not, Or, Seq

ATOM_NAMES = ["a", "b", "c"]


def atoms_st():
    plain = st.sampled_from([Atom(n) for n in ATOM_NAMES])
    with_args = st.builds(
        Atom,
        st.sampled_from(["reach", "avoid"]),
        st.tuples(st.integers(0, 2), st.integers(0, 2)),
    )
    return st.one_of(plain, with_args)


def preds_st(atom=None, max_leaves: int = 6):
    base = st.one_of(
        atom if atom is not None else st.sampled_from([Atom(n) for n in ATOM_NAMES]),
        st.builds(Const, st.booleans()),
    )
    return st.recursive(
        base,
        lambda p: st.one_of(st.builds(Not, p), st.builds(And, p, p), st.builds(Or, p, p)),
        max_leaves=max_leaves,
    )


def specs_st(pred=None, max_leaves: int = 5):
    pred = pred if pred is not None else preds_st(max_leaves=3)
    base = st.builds(Achieve, pred)
    return st.recursive(
        base,
        lambda s: st.one_of(
            st.builds(Ensuring, s, pred),
            st.builds(Seq, s, s),
            st.builds(Choice, s, s),
        ),
        max_leaves=max_leaves,
    )


@st.composite
def traces_st(draw, atoms=None, min_len: int = 1, max_len: int = 7):
    """A finite trajectory of Boolean valuations: {Atom: bool array (t + 1)}."""
    atoms = atoms or [Atom(n) for n in ATOM_NAMES]
    n = draw(st.integers(min_len, max_len))
    return {
        a: np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)), dtype=bool)
        for a in atoms
    }
