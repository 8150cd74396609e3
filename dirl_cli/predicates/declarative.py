"""Atomic predicates declared in an env file (``atoms:``), compiled to a :class:`Program`.

::

    atoms:
      at:                                # at(cx, cy): within 0.3 of the point (cx, cy)
        params: [cx, cy]
        doc: within 0.3 of (cx, cy)
        ball: {dims: [x, y], center: [cx, cy], radius: 0.3}
      right_half:
        halfspace: {dims: [x], normal: [1], offset: 0}     # x >= 0
      in_room:
        box: {dims: [x, y], low: [-1, -1], high: [1, 1]}
      clear:
        params: [cx, cy, r]
        not: {ball: {dims: [x, y], center: [cx, cy], radius: r}}

Forms (each value positive exactly where the predicate holds, and distance-like):

* ``ball {dims, center, radius}``: ``radius - ||o[dims] - center||``;
* ``box {dims, low, high}``: inside, the margin to the nearest face; outside, minus the
  L1 distance to the box (the rooms worlds' ``reach``);
* ``halfspace {dims, normal, offset}``: ``(normal . o[dims] - offset) / ||normal||``, the
  signed distance to the plane, positive on the side the normal points to;
* ``not F`` (minus), ``all [F, ...]`` (min) and ``any [F, ...]`` (max).

``dims`` are names from the env file's ``observation:`` (or positions); every number may
be a parameter's name (``-p``: its opposite). Each atom binds to one :class:`~dirl_cli.predicates.program.Program`,
so training, TorchScript and ONNX export read the same expression and need no code of the
env's. Imports numpy only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from dirl_cli.core.errors import KeyProblem, did_you_mean
from dirl_cli.predicates import NUMBER, PredicateRegistry
from dirl_cli.predicates.program import (
    Expr,
    Program,
    box_margin,
    fold,
    if_positive,
    maximum,
    minimum,
    norm,
    obs,
)

__all__ = ["FORMS", "AtomProblem", "check_atoms", "registry_from_atoms"]

FORMS = ("ball", "box", "halfspace", "not", "all", "any")
MAX_ATOMS = 1000
MAX_FORM_DEPTH = 16


class AtomProblem(KeyProblem):
    """A problem at ``keys`` of the env file (under ``atoms``)."""

    section = ("atoms",)


_FIELDS = {
    "ball": ("dims", "center", "radius"),
    "box": ("dims", "low", "high"),
    "halfspace": ("dims", "normal", "offset"),
}


class _Compiler:
    def __init__(
        self,
        names: Sequence[str],
        obs_dim: int | None,
        params: Sequence[str],
        derived: dict[str, Expr] | None = None,
    ):
        self.names = list(names)
        self.obs_dim = obs_dim
        self.params = list(params)
        self.derived = dict(derived or {})

    def number(self, v: Any, args: dict[str, float] | None, where: tuple) -> float:
        if isinstance(v, str):
            if v.startswith("-") and v[1:] in self.params:  # a parameter's opposite
                return -1.0 if args is None else -float(args[v[1:]])
            if v not in self.params:
                raise AtomProblem(
                    f"`{v}` is neither a number nor a parameter of this atom"
                    f"{did_you_mean(v, self.params)}",
                    *where,
                )
            return 1.0 if args is None else float(args[v])
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise AtomProblem("must be a finite number or a parameter's name", *where)
        return float(v)

    def numbers(self, v: Any, n: int, args, where: tuple) -> list[float]:
        if not isinstance(v, list) or len(v) != n:
            raise AtomProblem(f"must be a list of {n} numbers (one per dim)", *where)
        return [self.number(x, args, (*where, i)) for i, x in enumerate(v)]

    def coords(self, v: Any, where: tuple) -> list[Expr]:
        """``dims`` as expressions: observation coordinates, or derived ones."""
        if not isinstance(v, list) or not v:
            raise AtomProblem("`dims` must be a non-empty list of coordinate names", *where)
        return [
            self.derived[d]
            if isinstance(d, str) and d in self.derived and d not in self.names
            else obs(self.dim(d, where, i))
            for i, d in enumerate(v)
        ]

    def dims(self, v: Any, where: tuple) -> list[int]:
        """``dims`` as positions (observation coordinates only)."""
        if not isinstance(v, list) or not v:
            raise AtomProblem("`dims` must be a non-empty list of coordinate names", *where)
        return [self.dim(d, where, i) for i, d in enumerate(v)]

    def dim(self, d: Any, where: tuple, i: int) -> int:
        if isinstance(d, str):
            if d not in self.names:
                hint = did_you_mean(d, self.names + list(self.derived))
                if not self.names:
                    hint = " (name the coordinates with `names:` under `observation:`)"
                raise AtomProblem(f"`{d}` names no observation coordinate{hint}", *where, i)
            return self.names.index(d)
        if isinstance(d, int) and not isinstance(d, bool):
            if d < 0 or (self.obs_dim is not None and d >= self.obs_dim):
                raise AtomProblem(
                    f"position {d} is outside the observation's {self.obs_dim} coordinates",
                    *where,
                    i,
                )
            return d
        raise AtomProblem("each dim is a coordinate name or a position", *where, i)

    def form(self, body: Any, args, where: tuple, depth: int = 0) -> Expr:
        if depth > MAX_FORM_DEPTH:
            raise AtomProblem(f"forms nest at most {MAX_FORM_DEPTH} deep", *where)
        if not isinstance(body, dict):
            raise AtomProblem(f"a predicate is a mapping with one of: {', '.join(FORMS)}", *where)
        forms = [k for k in body if k in FORMS]
        if len(forms) != 1:
            raise AtomProblem(
                f"give exactly one of: {', '.join(FORMS)} (found "
                f"{', '.join(forms) if forms else 'none'})",
                *where,
            )
        (f,) = forms
        value = body[f]
        w = (*where, f)
        if f in ("not",):
            return -self.form(value, args, w, depth + 1)
        if f in ("all", "any"):
            if not isinstance(value, list) or not value:
                raise AtomProblem(f"`{f}` takes a non-empty list of predicates", *w)
            parts = [self.form(p, args, (*w, i), depth + 1) for i, p in enumerate(value)]
            return fold(minimum if f == "all" else maximum, parts)
        return self.shape(f, value, args, w)

    def shape(self, f: str, value: Any, args, w: tuple) -> Expr:
        """A ``ball``, ``box`` or ``halfspace`` form (its mapping ``value``) as an expression."""
        if not isinstance(value, dict):
            raise AtomProblem(f"`{f}` takes a mapping {{{', '.join(_FIELDS[f])}}}", *w)
        for k in value:
            if k not in _FIELDS[f]:
                raise AtomProblem(f"unknown key `{k}`{did_you_mean(str(k), _FIELDS[f])}", *w, k)
        for k in _FIELDS[f]:
            if k not in value:
                raise AtomProblem(f"`{f}` needs `{k}`", *w)
        dims = self.coords(value["dims"], (*w, "dims"))
        if f == "ball":
            centre = self.numbers(value["center"], len(dims), args, (*w, "center"))
            radius = self.number(value["radius"], args, (*w, "radius"))
            return radius - norm([d - c for d, c in zip(dims, centre, strict=True)])
        if f == "box":
            low = self.numbers(value["low"], len(dims), args, (*w, "low"))
            high = self.numbers(value["high"], len(dims), args, (*w, "high"))
            if args is not None and any(lo > hi for lo, hi in zip(low, high, strict=True)):
                raise AtomProblem("`low` must not exceed `high`", *w)
            if all(d.op == "obs" for d in dims):
                return box_margin([int(d.value) for d in dims], low, high)
            return _box_margin_of(dims, low, high)
        normal = self.numbers(value["normal"], len(dims), args, (*w, "normal"))
        offset = self.number(value["offset"], args, (*w, "offset"))
        length = math.sqrt(sum(n * n for n in normal))
        if (args is not None and length == 0) or not any(n != 0 for n in normal):
            raise AtomProblem("`normal` must not be zero", *w, "normal")
        terms = [(n / length) * d for d, n in zip(dims, normal, strict=True) if n != 0]
        return fold(Expr.__add__, terms) - offset / length


def _box_margin_of(dims: Sequence[Expr], low: Sequence[float], high: Sequence[float]) -> Expr:
    """:func:`box_margin` over coordinate expressions (derived coordinates among them)."""
    m = [minimum(d - float(lo), float(hi) - d) for d, lo, hi in zip(dims, low, high, strict=True)]
    inner = fold(minimum, m)
    outer = fold(Expr.__add__, (minimum(mk, 0.0) for mk in m))
    return if_positive(inner, inner, outer)


def _entries(value: Any):
    if not isinstance(value, dict) or not value:
        raise AtomProblem("`atoms` must map predicate names to a form (ball, box, ...)")
    if len(value) > MAX_ATOMS:
        raise AtomProblem(f"at most {MAX_ATOMS} atoms")
    for name, body in value.items():
        if not isinstance(name, str) or not name.isidentifier():
            raise AtomProblem(f"`{name}` is not a predicate name (letters, digits, `_`)", name)
        if not isinstance(body, dict):
            raise AtomProblem(f"`{name}` must be a mapping with one of: {', '.join(FORMS)}", name)
        params = body.get("params", [])
        if not isinstance(params, list) or not all(
            isinstance(p, str) and p.isidentifier() for p in params
        ):
            raise AtomProblem("`params` must be a list of parameter names", name, "params")
        if len(set(params)) != len(params):
            raise AtomProblem("a parameter is named twice", name, "params")
        doc = body.get("doc", "")
        if not isinstance(doc, str):
            raise AtomProblem("`doc` must be text", name, "doc")
        form = {k: v for k, v in body.items() if k not in ("params", "doc")}
        yield name, params, doc, form


def check_atoms(
    value: Any,
    names: Sequence[str],
    obs_dim: int | None = None,
    derived: dict[str, Expr] | None = None,
) -> None:
    """Every atom's structure, with the parameters standing in (no env needed);
    ``derived``: the env file's derived coordinates (:mod:`dirl_cli.predicates.derived`)."""
    for name, params, _, form in _entries(value):
        _Compiler(names, obs_dim, params, derived).form(form, None, (name,))


def registry_from_atoms(
    value: Any,
    names: Sequence[str],
    obs_dim: int,
    registry: PredicateRegistry | None = None,
    derived: dict[str, Expr] | None = None,
) -> PredicateRegistry:
    """The atoms as a registry (added to ``registry`` when given): each binds, for its
    arguments, to a :class:`Program`; atoms may use the ``derived`` coordinates."""
    reg = registry if registry is not None else PredicateRegistry("gymnasium")
    for name, params, doc, form in _entries(value):
        comp = _Compiler(names, obs_dim, params, derived)
        comp.form(form, None, (name,))  # structure errors first, located

        def bind(args, envdef, _c=comp, _f=form, _n=name, _p=params):
            values = dict(zip(_p, (float(a) for a in args), strict=True))
            label = f"{_n}({', '.join(f'{a:g}' for a in values.values())})" if _p else _n
            return Program(_c.form(_f, values, (_n,)), label)

        def validate(args, envdef, _c=comp, _f=form, _n=name, _p=params):
            try:
                _c.form(_f, dict(zip(_p, (float(a) for a in args), strict=True)), (_n,))
            except AtomProblem as e:
                return e.message
            return None

        reg.register(
            name, [(p, NUMBER) for p in params], doc=doc or _describe(form), validate=validate
        )(bind)
    return reg


def _describe(form: dict[str, Any]) -> str:
    (f,) = [k for k in form if k in FORMS]
    return {"ball": "in a ball", "box": "in a box", "halfspace": "in a half-space"}.get(
        f, f"{f} of predicates"
    )


def shapes(value: Any, names: Sequence[str], name: str, args: Sequence[Any]) -> list[tuple]:
    """The regions atom ``name(args)`` is made of, for pictures: ``("ball", dims, center,
    radius)``, ``("box", dims, low, high)`` and ``("halfspace", dims, normal, offset)`` (dims
    as positions) of its form and of the members of an ``all``/``any``; none for negations."""
    if not isinstance(value, dict) or name not in value:
        return []
    ((n, params, _, form),) = list(_entries({name: value[name]}))
    comp = _Compiler(names, None, params)
    values = dict(zip(params, (float(a) for a in args), strict=True))
    out: list[tuple] = []

    def visit(body: Any, where: tuple) -> None:
        (f,) = [k for k in body if k in FORMS]
        v = body[f]
        if f in ("all", "any"):
            for i, p in enumerate(v):
                visit(p, (*where, f, i))
        elif f in ("ball", "box") and not all(
            isinstance(d, int) or d in comp.names for d in v["dims"]
        ):
            return  # over a derived coordinate: not a region of the picture's plane
        elif f == "ball":
            dims = comp.dims(v["dims"], where)
            centre = comp.numbers(v["center"], len(dims), values, where)
            out.append(("ball", dims, centre, comp.number(v["radius"], values, where)))
        elif f == "box":
            dims = comp.dims(v["dims"], where)
            low = comp.numbers(v["low"], len(dims), values, where)
            out.append(("box", dims, low, comp.numbers(v["high"], len(dims), values, where)))
        elif f == "halfspace":
            dims = comp.dims(v["dims"], where)
            normal = comp.numbers(v["normal"], len(dims), values, where)
            out.append(("halfspace", dims, normal, comp.number(v["offset"], values, where)))

    visit(form, (n,))
    return out
