"""Fill typed dataclasses from YAML mappings, rejecting unknown keys with a "did you mean".

Every error names the file, the line and column of the offending key or value, and what
was expected. Supported field types: bool, int, float, str, ``X | None``, tuples (fixed or
``tuple[X, ...]``), ``dict[str, X]``, nested dataclasses, and ``Annotated[X, Range(..)]`` /
``Annotated[X, Len(..)]`` for bounds checked at load time, and ``NotAbove(..)`` /
``WeightsFit(..)`` for what a field may be given its dataclass's other fields (checked once
the whole dataclass is filled)::

    directions: Annotated[int, Range(1, 10_000)] = 30
    top: Annotated[int, Range(1, 10_000), NotAbove("directions")] = 15
    hidden: Annotated[tuple[Annotated[int, Range(1, MAX_WIDTH)], ...], Len(1, 16)] = (30, 30)

Every float is finite (NaN and infinities are refused whatever the bounds), and a number too
large for a float is refused, not turned into an OverflowError.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import types
import typing
from typing import Annotated, Any, Protocol, get_args, get_origin, get_type_hints, runtime_checkable

from dirl_cli.core.errors import ConfigError, did_you_mean
from dirl_cli.core.limits import ARRAY_BUDGET, gib, mlp_weights
from dirl_cli.files.yamlio import Located


def _num(x: float) -> str:
    if isinstance(x, int):
        if abs(x) >= 10**15:
            return f"a {len(str(abs(x)))}-digit integer"
        return f"{x:,}" if abs(x) >= 10_000 else str(x)
    return f"{x:g}"


def _setting(keys: tuple) -> str:
    names = [k for k in keys if isinstance(k, str)]
    name = f"`{names[-1]}`" if names else "the value"
    return f"each value of {name}" if keys and not isinstance(keys[-1], str) else name


class _Bound:
    """A declared bound: :meth:`problem` says what a value breaks, :meth:`check` raises it
    located at the value's key."""

    def problem(self, value: Any, name: str) -> str | None:  # pragma: no cover - abstract
        raise NotImplementedError

    def check(self, value: Any, loc: Located, keys: tuple) -> None:
        why = self.problem(value, _setting(keys))
        if why is not None:
            raise loc.error(why, *keys)


@dataclasses.dataclass(frozen=True)
class Range(_Bound):
    """Bounds of a number: ``lo <= x <= hi`` (``open_lo``/``open_hi``: strict); ``why`` says
    where a size bound comes from and is appended to the message."""

    lo: float | None = None
    hi: float | None = None
    open_lo: bool = False
    open_hi: bool = False
    why: str = ""

    def problem(self, value: Any, name: str) -> str | None:
        """What is wrong with ``value`` for the setting ``name``, or None."""
        if value is None:
            return None
        if isinstance(value, float) and not math.isfinite(value):
            return f"{name} must be a finite number, got {value}"
        low = self.lo is not None and (value <= self.lo if self.open_lo else value < self.lo)
        high = self.hi is not None and (value >= self.hi if self.open_hi else value > self.hi)
        if not (low or high):
            return None
        if isinstance(value, float) and self.lo is not None and self.hi is not None:
            a, b = "(" if self.open_lo else "[", ")" if self.open_hi else "]"
            bound = f"in {a}{_num(self.lo)}, {_num(self.hi)}{b}"
        elif low:
            bound = f"{'greater than' if self.open_lo else 'at least'} {_num(self.lo)}"
        else:
            bound = f"{'less than' if self.open_hi else 'at most'} {_num(self.hi)}"
        why = f" ({self.why})" if self.why and high else ""
        return f"{name} must be {bound}, got {_num(value)}{why}"


@dataclasses.dataclass(frozen=True)
class Len(_Bound):
    """Bounds of the number of items of a list or mapping."""

    lo: int = 0
    hi: int | None = None
    why: str = ""

    def problem(self, value: Any, name: str) -> str | None:
        """What is wrong with the size of ``value`` for the setting ``name``, or None."""
        if value is None:
            return None
        n = len(value)
        if n < self.lo:
            return f"{name} needs at least {self.lo} item(s), got {n}"
        if self.hi is not None and n > self.hi:
            why = f" ({self.why})" if self.why else ""
            return f"{name} has {n:,} items; at most {self.hi:,} are allowed{why}"
        return None


@dataclasses.dataclass(frozen=True)
class OneOf(_Bound):
    """The allowed values of a string setting."""

    values: tuple[str, ...]

    def problem(self, value: Any, name: str) -> str | None:
        """What is wrong with ``value`` for the setting ``name``, or None."""
        if value is None or value in self.values:
            return None
        return f"{name} must be one of {', '.join(self.values)}, got {value!r}"


class _Joint:
    """A declared bound on a field that its dataclass's other fields take part in:
    :meth:`problem_in` says what the filled dataclass breaks."""

    def problem_in(self, cfg: Any, name: str) -> str | None:  # pragma: no cover - abstract
        raise NotImplementedError


@dataclasses.dataclass(frozen=True)
class NotAbove(_Joint):
    """The field is at most the dataclass's field ``other`` (ARS's ``top <= directions``)."""

    other: str

    def problem_in(self, cfg: Any, name: str) -> str | None:
        """What is wrong with field ``name`` of ``cfg``, or None."""
        value, other = getattr(cfg, name), getattr(cfg, self.other)
        if value is None or other is None or value <= other:
            return None
        return f"`{name}` ({value}) cannot exceed `{self.other}` ({other})"


@dataclasses.dataclass(frozen=True)
class WeightsFit(_Joint):
    """The field is an MLP's hidden widths whose weights, ``copies`` copies of ``nbytes``
    bytes each (times every field named in ``times``), fit one array of
    :data:`~dirl_cli.core.limits.ARRAY_BUDGET`; ``what`` says what the copies are."""

    copies: int
    nbytes: int
    what: str
    times: tuple[str, ...] = ()

    def problem_in(self, cfg: Any, name: str) -> str | None:
        """What is wrong with field ``name`` of ``cfg``, or None."""
        hidden = getattr(cfg, name)
        need = self.copies * self.nbytes * mlp_weights(hidden)
        for t in self.times:
            need *= getattr(cfg, t)
        if need <= ARRAY_BUDGET:
            return None
        given = "".join(f" with {getattr(cfg, t)} {t}" for t in self.times)
        return (
            f"`{name}` {list(hidden)}{given} needs {gib(need)} {self.what}; "
            f"at most {gib(ARRAY_BUDGET)}"
        )


def joint_problems(cfg: Any, hints: dict[str, Any]) -> list[tuple[str, str]]:
    """(field, why) for every :class:`NotAbove`/:class:`WeightsFit` bound declared on a field
    of dataclass ``cfg`` (``hints``: its type hints, extras included) that its values break."""
    out = []
    for f in dataclasses.fields(cfg):
        tp = hints.get(f.name, Any)
        if get_origin(tp) in (typing.Union, types.UnionType):  # X | None: X's marks
            tp = next((a for a in get_args(tp) if a is not type(None)), tp)
        if get_origin(tp) is not Annotated:
            continue
        for mark in get_args(tp)[1:]:
            if isinstance(mark, _Joint) and (why := mark.problem_in(cfg, f.name)):
                out.append((f.name, why))
    return out


def bound_problems(tp: Any, value: Any, name: str) -> list[str]:
    """The ``Range``/``Len`` bounds declared in type ``tp`` that ``value`` breaks (for values
    built in Python rather than read from YAML, where :func:`convert` checks them)."""
    origin = get_origin(tp)
    if origin is Annotated:
        inner, *marks = get_args(tp)
        out = [
            w
            for m in marks
            if isinstance(m, Range | Len | OneOf)
            for w in [m.problem(value, name)]
            if w
        ]
        return out + bound_problems(inner, value, name)
    if origin in (typing.Union, types.UnionType):
        if value is None:
            return []
        options = [a for a in get_args(tp) if a is not type(None)]
        return bound_problems(options[0], value, name) if len(options) == 1 else []
    if origin is tuple and isinstance(value, tuple | list):
        args = get_args(tp)
        each = [args[0]] * len(value) if len(args) == 2 and args[1] is Ellipsis else list(args)
        return [
            w
            for t, v in zip(each, value, strict=False)
            for w in bound_problems(t, v, f"each value of {name}")
        ]
    if isinstance(value, float) and not math.isfinite(value):
        return [f"{name} must be a finite number, got {value}"]
    return []


def _type_name(tp) -> str:
    origin = get_origin(tp)
    if origin is Annotated:
        return _type_name(get_args(tp)[0])
    if tp is bool:
        return "true or false"
    if tp is int:
        return "an integer"
    if tp is float:
        return "a number"
    if tp is str:
        return "a string"
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in get_args(tp) if a is not type(None))
    if origin is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_type_name(args[0]).removeprefix('a ').removeprefix('an ')}s"
        return f"a list of {len(args)} values"
    if origin is dict:
        return "a mapping"
    if dataclasses.is_dataclass(tp):
        return "a mapping"
    return getattr(tp, "__name__", str(tp))


def convert(value: Any, tp, loc: Located, keys: tuple) -> Any:
    """Check ``value`` against type ``tp`` and convert it (lists -> tuples, int -> float)."""
    origin = get_origin(tp)
    if tp is Any:
        return value
    if origin is Annotated:
        return _annotated(value, tp, loc, keys)
    if origin in (typing.Union, types.UnionType):
        return _union(value, tp, loc, keys)
    if tp in (bool, int, float, str):
        return _scalar(value, tp, loc, keys)
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise loc.error(f"expected {_type_name(tp)}, got {_describe(value)}", *keys)
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(convert(v, args[0], loc, (*keys, i)) for i, v in enumerate(value))
        if len(value) != len(args):
            raise loc.error(f"expected a list of {len(args)} values, got {len(value)}", *keys)
        return tuple(
            convert(v, a, loc, (*keys, i)) for i, (v, a) in enumerate(zip(value, args, strict=True))
        )
    if origin is dict:
        if not isinstance(value, dict):
            raise loc.error(f"expected a mapping, got {_describe(value)}", *keys)
        kt, vt = get_args(tp)
        return {
            convert(k, kt, loc, (*keys, k)): convert(v, vt, loc, (*keys, k))
            for k, v in value.items()
        }
    if dataclasses.is_dataclass(tp):
        return fill(tp, value, loc, keys)
    raise TypeError(f"unsupported field type {tp!r}")  # pragma: no cover


def _annotated(value: Any, tp, loc: Located, keys: tuple) -> Any:
    base, *bounds = get_args(tp)
    if isinstance(value, list | dict):  # count before converting every item
        for b in bounds:
            if isinstance(b, Len):
                b.check(value, loc, keys)
    out = convert(value, base, loc, keys)
    for b in bounds:
        if isinstance(b, Range | Len | OneOf):
            b.check(out, loc, keys)
    return out


def _union(value: Any, tp, loc: Located, keys: tuple) -> Any:
    args = get_args(tp)
    if value is None and type(None) in args:
        return None
    alts = [a for a in args if a is not type(None)]
    if len(alts) == 1:  # `X | None`: X's own message (a bound, a nested key)
        return convert(value, alts[0], loc, keys)
    for a in alts:
        try:
            return convert(value, a, loc, keys)
        except ConfigError:  # the value is not this alternative; try the next
            continue
    raise loc.error(f"expected {_type_name(tp)}, got {_describe(value)}", *keys)


def _scalar(value: Any, tp, loc: Located, keys: tuple) -> Any:
    if tp is bool and isinstance(value, bool):
        return value
    if tp is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    if tp is int and isinstance(value, float) and math.isfinite(value) and value.is_integer():
        return int(value)
    if tp is float and isinstance(value, int | float) and not isinstance(value, bool):
        try:
            out = float(value)
        except OverflowError:
            raise loc.error(
                f"{_setting(keys)} is too large for a number ({len(str(abs(value)))} digits)",
                *keys,
            ) from None
        if not math.isfinite(out):
            raise loc.error(f"{_setting(keys)} must be a finite number, got {value}", *keys)
        return out
    if tp is str and isinstance(value, str):
        return value
    raise loc.error(f"expected {_type_name(tp)}, got {_describe(value)}", *keys)


def _describe(value: Any) -> str:
    if value is None:
        return "nothing"
    if isinstance(value, bool):
        return f"`{str(value).lower()}`"
    if isinstance(value, str):
        return f"the string {_clip(repr(value))}"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, int) and abs(value) >= 10**40:
        return f"an integer of {len(str(abs(value)))} digits"
    return f"`{_clip(str(value))}`"


def _clip(s: str, n: int = 60) -> str:
    return s if len(s) <= n else s[: n - 3] + "..."


def fill(cls, data: Any, loc: Located, keys: tuple = (), skip: set[str] | None = None):
    """Build dataclass ``cls`` from mapping ``data`` (fields not given keep their defaults)."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise loc.error(f"expected a mapping of settings, got {_describe(data)}", *keys)
    hints = get_type_hints(cls, include_extras=True)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    skip = skip or set()
    kwargs = {}
    for k, v in data.items():
        if k in skip:
            continue
        if not isinstance(k, str) or k not in fields:
            where = ".".join(str(x) for x in keys) or "the top level"
            raise loc.error(
                f"unknown key `{k}` in {where}{did_you_mean(str(k), fields)}", *keys, k, key=True
            )
        kwargs[k] = convert(v, hints[k], loc, (*keys, k))
    missing = [
        n
        for n, f in fields.items()
        if n not in kwargs
        and n not in skip
        and f.default is dataclasses.MISSING
        and f.default_factory is dataclasses.MISSING
    ]
    if missing:
        where = ".".join(str(x) for x in keys) or "the top level"
        raise loc.error(f"missing required key `{missing[0]}` in {where}", *keys)
    return cls(**kwargs)


def field_problems(cfg: Any) -> list[tuple[str, str]]:
    """(field, why) for every field of dataclass ``cfg`` that breaks the bounds its type
    declares: its own (``Range``, ``Len``, ``OneOf``), then those its dataclass's other
    fields take part in (:func:`joint_problems`)."""
    hints = get_type_hints(type(cfg), include_extras=True)
    own = [
        (f.name, why)
        for f in dataclasses.fields(cfg)
        for why in bound_problems(hints.get(f.name, Any), getattr(cfg, f.name), f"`{f.name}`")
    ]
    return own + joint_problems(cfg, hints)


def fill_checked(cls, data: Any, loc: Located, keys: tuple, skip: set[str] | None = None):
    """:func:`fill`, then every bound declared on the fields (defaults too), those the other
    fields take part in as well (:func:`field_problems`): the first problem is an error
    located at its field's key. A setting read from a task file is filled and checked here,
    in one pass (docs/benchmarks.md, "The walk of a setting")."""
    obj = fill(cls, data, loc, keys, skip)
    for field_name, why in field_problems(obj):
        raise loc.error(why, *keys, field_name)
    return obj


def new_defaults(**defaults: Any):
    """A class decorator, under ``@dataclass``, that gives inherited fields new defaults and
    keeps their declared types (bounds included) and places::

        @dataclass
        @new_defaults(top=8, hidden=(30, 30))
        class RolloutARSConfig(ARSUpdate): ...
    """

    def apply(cls: type) -> type:
        hints: dict[str, Any] = {}
        for base in cls.__mro__[1:]:
            if dataclasses.is_dataclass(base):
                hints = {**get_type_hints(base, include_extras=True), **hints}
        own = dict(inspect.get_annotations(cls))
        for name, value in defaults.items():
            if name not in hints or name in own:
                raise TypeError(f"{cls.__name__}: `{name}` is not an inherited field")
            own[name] = hints[name]
            setattr(cls, name, value)
        cls.__annotations__ = own
        return cls

    return apply


@runtime_checkable
class InertFields(Protocol):
    """Settings whose fields can do nothing, given the others' values (TD3's early-stop
    fields while ``stop_success`` is None): an edge's key and random streams leave them out
    (:func:`key_plain`), so a setting added switched off keeps every edge that learned
    before it."""

    def inert_fields(self) -> tuple[str, ...]: ...


def key_plain(settings: Any) -> dict[str, Any]:
    """A learner's settings as an edge's key and streams take them: :func:`to_plain`, less
    the fields they declare inert (:class:`InertFields`)."""
    plain = to_plain(settings)
    for name in settings.inert_fields() if isinstance(settings, InertFields) else ():
        plain.pop(name, None)
    return plain


def to_plain(obj: Any) -> Any:
    """A dataclass tree -> JSON-able dicts/lists (for manifests)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple | list):
        return [to_plain(x) for x in obj]
    if isinstance(obj, dict):
        return {str(k): to_plain(v) for k, v in obj.items()}
    return obj
