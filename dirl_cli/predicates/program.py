"""A predicate's quantitative value written once, as a small program over the observation.

A program is an immutable expression tree (:class:`Expr`) over the coordinates of one
observation: ``obs(i)``, constants, ``+``, ``-``, ``*``, unary ``-``, ``abs``,
:func:`minimum`, :func:`maximum` and the declared primitives :func:`sqrt` and
:func:`if_positive`. Python operators build it::

    from dirl_cli.predicates.program import Program, obs, sqrt
    x, y = obs(0), obs(1)
    near = Program(0.5 - sqrt((x - 3.0) * (x - 3.0) + y * y), "near(3, 0)")

Several interpreters read the same tree, like lark's ``Transformer``/``Interpreter``:

* :class:`Program` compiles it once into a plain numpy function (what training calls: the
  generated code does the operations in the tree's order, nothing more, so its values and
  its speed are those of the same function written by hand);
* :mod:`dirl_cli.export.torchscript` into a scriptable torch module, :mod:`dirl_cli.export.onnx`
  into ONNX nodes;
* :func:`to_json` / :func:`from_json` into the JSON form the export manifests carry.

A bound atomic predicate is a :class:`Program` (the built-in worlds' are), or any callable
with a ``primitive()`` method returning an :class:`Expr`, a :class:`Program` or the JSON
form (older ``box``/``ball``/``affine`` forms included): :func:`program_of`. This module
imports numpy only.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from dirl_cli.core.errors import DirlError

BINARY = ("add", "sub", "mul", "min", "max")
UNARY = ("neg", "abs", "sqrt")
OPS = ("obs", "const", *BINARY, *UNARY, "if_positive")


@dataclass(frozen=True, eq=False)
class Expr:
    """One node: ``op`` over ``args``; ``value`` is the index of ``obs`` or the constant."""

    op: str
    args: tuple[Expr, ...] = ()
    value: float = 0.0

    def __add__(self, other: Any) -> Expr:
        return Expr("add", (self, lift(other)))

    def __radd__(self, other: Any) -> Expr:
        return Expr("add", (lift(other), self))

    def __sub__(self, other: Any) -> Expr:
        return Expr("sub", (self, lift(other)))

    def __rsub__(self, other: Any) -> Expr:
        return Expr("sub", (lift(other), self))

    def __mul__(self, other: Any) -> Expr:
        return Expr("mul", (self, lift(other)))

    def __rmul__(self, other: Any) -> Expr:
        return Expr("mul", (lift(other), self))

    def __neg__(self) -> Expr:
        return Expr("neg", (self,))

    def __abs__(self) -> Expr:
        return Expr("abs", (self,))


def obs(i: int) -> Expr:
    """Coordinate ``i`` of the observation."""
    return Expr("obs", (), int(i))


def const(x: float) -> Expr:
    return Expr("const", (), float(x))


def lift(x: Any) -> Expr:
    if isinstance(x, Expr):
        return x
    if isinstance(x, bool) or not isinstance(x, int | float | np.integer | np.floating):
        raise TypeError(f"a program takes numbers and expressions, got {x!r}")
    return const(float(x))


def minimum(a: Any, b: Any) -> Expr:
    return Expr("min", (lift(a), lift(b)))


def maximum(a: Any, b: Any) -> Expr:
    return Expr("max", (lift(a), lift(b)))


def sqrt(a: Any) -> Expr:
    """Primitive: the square root."""
    return Expr("sqrt", (lift(a),))


def if_positive(cond: Any, then: Any, other: Any) -> Expr:
    """Primitive: ``then`` where ``cond > 0``, else ``other``."""
    return Expr("if_positive", (lift(cond), lift(then), lift(other)))


def fold(op: Callable[[Any, Any], Expr], items: Iterable[Any]) -> Expr:
    """``op`` folded from the left: ``op(op(a, b), c)``."""
    it = iter(items)
    first = next(it, None)
    if first is None:
        raise ValueError("fold needs at least one item")
    out = lift(first)
    for x in it:
        out = op(out, x)
    return out


def norm(parts: Sequence[Any]) -> Expr:
    """Euclidean norm, ``sqrt(((a*a + b*b) + c*c) ...)`` summed left to right."""
    return sqrt(fold(Expr.__add__, (lift(p) * lift(p) for p in parts)))


def box_margin(dims: Sequence[int], low: Sequence[float], high: Sequence[float]) -> Expr:
    """Inside the box its L-inf margin, outside minus its L1 distance (rooms ``reach``)."""
    m = [
        minimum(obs(i) - float(lo), float(hi) - obs(i))
        for i, lo, hi in zip(dims, low, high, strict=True)
    ]
    inner = fold(minimum, m)
    outer = fold(Expr.__add__, (minimum(mk, 0.0) for mk in m))
    return if_positive(inner, inner, outer)


def obs_dims(e: Expr) -> set[int]:
    """The observation coordinates ``e`` reads."""
    if e.op == "obs":
        return {int(e.value)}
    out: set[int] = set()
    for a in e.args:
        out |= obs_dims(a)
    return out


# ------------------------------------------------------------------ numpy


@dataclass(frozen=True)
class Step:
    """One instruction of a linearised program: ``op`` over earlier steps ``args``."""

    op: str
    args: tuple[int, ...]
    value: float


def linearize(e: Expr) -> list[Step]:
    """The program as instructions in evaluation order (the last one is the value); one
    shared subtree object (``m`` in ``m * m``) is computed once. Every backend runs these."""
    index: dict[int, int] = {}
    steps: list[Step] = []

    def visit(node: Expr) -> int:
        if id(node) not in index:
            args = tuple(visit(a) for a in node.args)
            index[id(node)] = len(steps)
            steps.append(Step(node.op, args, float(node.value)))
        return index[id(node)]

    visit(e)
    return steps


_NUMPY_OPS = {
    "add": "{0} + {1}",
    "sub": "{0} - {1}",
    "mul": "{0} * {1}",
    "min": "minimum({0}, {1})",
    "max": "maximum({0}, {1})",
    "neg": "-{0}",
    "abs": "absolute({0})",
    "sqrt": "np_sqrt({0})",
    "if_positive": "where({0} > 0.0, {1}, {2})",
}


def compile_numpy(e: Expr) -> Callable[[np.ndarray], np.ndarray]:
    """``e`` as one numpy function of observations ``(..., d)`` -> ``(...)`` (float64)."""
    env: dict[str, Any] = {
        "asarray": np.asarray,
        "float64": np.float64,
        "minimum": np.minimum,
        "maximum": np.maximum,
        "absolute": np.absolute,
        "np_sqrt": np.sqrt,
        "where": np.where,
        "full": np.full,
    }
    lines = ["def value(o):", "    o = asarray(o, dtype=float64)"]
    steps = linearize(e)
    uses = [0] * len(steps)
    for st in steps:
        for a in st.args:
            uses[a] += 1
    # A value used once is written into its one user's expression, as by hand: numpy then
    # frees each temporary at once (named ones live to the end of the call).
    text: list[str] = []
    for k, st in enumerate(steps):
        if st.op == "const":
            env[f"c{k}"] = st.value  # a Python float, as a hand-written constant
            text.append(f"c{k}")
            continue
        if st.op == "obs":
            expr = f"o[..., {int(st.value)}]"
        else:
            expr = "(" + _NUMPY_OPS[st.op].format(*(text[a] for a in st.args)) + ")"
        if uses[k] > 1:
            lines.append(f"    v{k} = {expr}")
            expr = f"v{k}"
        text.append(expr)
    last = text[-1] + (".copy()" if steps[-1].op == "obs" else "")  # never a view of o
    if obs_dims(e):
        lines.append(f"    return {last}")
    else:  # no coordinate read: the same value for every observation
        lines.append(f"    return full(o.shape[:-1], {last})")
    code = compile("\n".join(lines) + "\n", "<dirl predicate program>", "exec")
    exec(code, env)  # source generated above from the tree's own operations and numbers
    return env["value"]


class Program:
    """A bound predicate: callable on observations ``(n, d)`` -> ``(n,)`` (or ``(d,)`` -> ``()``)."""

    def __init__(self, expr: Expr, label: str = ""):
        self.expr = expr
        self.label = label
        self._fn = compile_numpy(expr)

    def __call__(self, o: np.ndarray) -> np.ndarray:
        return self._fn(o)

    def primitive(self) -> Expr:
        return self.expr

    def __getstate__(self) -> dict[str, Any]:  # pickled without the generated function
        return {k: v for k, v in self.__dict__.items() if k != "_fn"}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._fn = compile_numpy(self.expr)

    def __repr__(self) -> str:
        return f"<program {self.label or to_json(self.expr)}>"


# ------------------------------------------------------------------ JSON form


def to_json(e: Expr) -> Any:
    """The JSON form: ``{"obs": i}``, ``{"const": x}``, ``{op: [args]}`` (``{op: arg}`` unary)."""
    if e.op == "obs":
        return {"obs": int(e.value)}
    if e.op == "const":
        v = float(e.value)
        return {"const": v if math.isfinite(v) else v > 0}  # +-inf as true / false
    if e.op in UNARY:
        return {e.op: to_json(e.args[0])}
    return {e.op: [to_json(a) for a in e.args]}


LEGACY = ("box", "ball", "affine")
_FORMS = (*OPS, *LEGACY)


def _fail(where: str, why: str) -> DirlError:
    return DirlError(f"primitive form of {where}: {why}")


def _floats(x: Any, where: str, what: str, n: int | None = None) -> list[float]:
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise _fail(where, f"`{what}` must be a list of numbers") from None
    if a.ndim != 1 or (n is not None and len(a) != n):
        raise _fail(where, f"`{what}` must be a list of {n if n is not None else 'some'} numbers")
    return [float(v) for v in a]


def _index(i: Any, obs_dim: int, where: str) -> int:
    if isinstance(i, bool) or not isinstance(i, int | np.integer):
        raise _fail(where, f"an observation index must be an integer, got {i!r}")
    if not 0 <= int(i) < obs_dim:
        raise _fail(where, f"observation index {int(i)} is outside 0..{obs_dim - 1}")
    return int(i)


def _dims(x: Any, obs_dim: int, where: str) -> list[int]:
    if not isinstance(x, list | tuple) or not x:
        raise _fail(where, "`dims` must be a non-empty list of observation indices")
    return [_index(i, obs_dim, where) for i in x]


def _legacy(form: str, body: Any, obs_dim: int, where: str) -> Expr:
    """The older ``box``/``ball``/``affine`` forms as expressions."""
    if not isinstance(body, dict):
        raise _fail(where, f"`{form}` takes a mapping")
    if form == "box":
        dims = _dims(body.get("dims"), obs_dim, where)
        low = _floats(body.get("low"), where, "low", len(dims))
        high = _floats(body.get("high"), where, "high", len(dims))
        return box_margin(dims, low, high)
    if form == "ball":
        radius = float(body.get("radius", 0.0))
        if "A" in body:
            A = np.asarray(body["A"], dtype=np.float64)
            if A.ndim != 2 or A.shape[1] != obs_dim:
                raise _fail(where, f"`A` must be a k x {obs_dim} matrix")
            b = _floats(body.get("b", [0.0] * len(A)), where, "b", len(A))
            rows = [
                _affine(np.flatnonzero(a).tolist(), a[a != 0].tolist(), c)
                for a, c in zip(A, b, strict=True)
            ]
            return radius - norm(rows)
        dims = _dims(body.get("dims"), obs_dim, where)
        centre = _floats(body.get("center"), where, "center", len(dims))
        return radius - norm([obs(i) - c for i, c in zip(dims, centre, strict=True)])
    dims = _dims(body.get("dims"), obs_dim, where)
    weights = _floats(body.get("weights", [1.0] * len(dims)), where, "weights", len(dims))
    return _affine(dims, weights, float(body.get("bias", 0.0)))


def _affine(dims: Sequence[int], weights: Sequence[float], bias: float) -> Expr:
    terms = [obs(i) if w == 1.0 else float(w) * obs(i) for i, w in zip(dims, weights, strict=True)]
    out = fold(Expr.__add__, terms) if terms else const(0.0)
    return out + bias if bias != 0.0 else out


def from_json(p: Any, obs_dim: int, where: str = "a predicate") -> Expr:
    """A program's JSON form (or a :class:`Expr`) as a checked expression."""
    if isinstance(p, Expr):
        _check(p, obs_dim, where)
        return p
    if not isinstance(p, dict) or len(p) != 1:
        raise _fail(where, f"expected a mapping with one of {', '.join(_FORMS)}, got {p!r}")
    ((form, body),) = p.items()
    if form == "obs":
        return obs(_index(body, obs_dim, where))
    if form == "const":
        if isinstance(body, bool):
            return const(math.inf if body else -math.inf)
        if not isinstance(body, int | float):
            raise _fail(where, f"`const` takes a number, true or false, got {body!r}")
        return const(float(body))
    if form in LEGACY:
        return _legacy(form, body, obs_dim, where)
    if form in UNARY:
        return Expr(form, (from_json(body, obs_dim, where),))
    if form not in OPS:
        raise _fail(where, f"unknown form `{form}`; expected one of {', '.join(_FORMS)}")
    if not isinstance(body, list | tuple) or not body:
        raise _fail(where, f"`{form}` takes a non-empty list of programs")
    args = [from_json(q, obs_dim, where) for q in body]
    if form in ("min", "max"):  # n-ary: folded from the left
        return fold(minimum if form == "min" else maximum, args)
    want = 3 if form == "if_positive" else 2
    if len(args) != want:
        raise _fail(where, f"`{form}` takes {want} programs, got {len(args)}")
    return Expr(form, tuple(args))


def _check(e: Expr, obs_dim: int, where: str) -> None:
    if e.op not in OPS:
        raise _fail(where, f"unknown operation `{e.op}`")
    if e.op == "obs":
        _index(int(e.value), obs_dim, where)
    for a in e.args:
        _check(a, obs_dim, where)


def program_of(fn: Any, obs_dim: int, where: str) -> Expr | None:
    """The checked program of a bound predicate, or None when it has no primitive form."""
    if isinstance(fn, Program):
        return from_json(fn.expr, obs_dim, where)
    prim = getattr(fn, "primitive", None)
    if not callable(prim):
        return None
    p = prim()
    if isinstance(p, Program):
        p = p.expr
    return from_json(p, obs_dim, where)
