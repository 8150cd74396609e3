"""Range checks of config dataclasses, declared once per field and run by one function.

A field says what it accepts in its metadata, ``x: int = field(default=1,
metadata=at_least(1))``; :func:`problems` lists ``(field, why)`` for every value that
cannot work, plus whatever the dataclass's own ``cross_problems()`` says about
combinations of fields. ``config.load_task`` turns the first into an error located at
the field's key. Learner, method and train/eval configs all use it, so a new config
dataclass gets its checks by declaring them, never by writing another ``problems()``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

Check = Callable[[str, Any], str | None]


def _meta(check: Check) -> dict[str, Check]:
    return {"check": check}


def at_least(lo: int) -> dict[str, Check]:
    """An integer >= ``lo`` (None passes: a field typed ``int | None`` may be unset)."""
    return _meta(lambda n, v: None if v is None or v >= lo else f"`{n}` must be at least {lo}")


def positive() -> dict[str, Check]:
    """A finite number > 0."""
    return _meta(lambda n, v: None if 0 < v < math.inf else f"`{n}` must be a positive number")


def non_negative() -> dict[str, Check]:
    """A finite number >= 0."""
    return _meta(
        lambda n, v: None if 0 <= v < math.inf else f"`{n}` must be a non-negative number"
    )


def unit(*, open_low: bool = False, none: str | None = None) -> dict[str, Check]:
    """A number in [0, 1] (or (0, 1] with ``open_low``); ``none``: None is allowed and
    means this (said in the message)."""
    text = "(0, 1]" if open_low else "[0, 1]"

    def check(n: str, v: Any) -> str | None:
        if v is None and none is not None:
            return None
        ok = v is not None and (0 < v if open_low else 0 <= v) and v <= 1
        return None if ok else f"`{n}` must be in {text}" + (f", or null to {none}" if none else "")

    return _meta(check)


def widths() -> dict[str, Check]:
    """A non-empty tuple of layer widths, each >= 1."""
    return _meta(
        lambda n, v: None
        if v and all(h >= 1 for h in v)
        else f"`{n}` must list at least one layer width, each >= 1"
    )


def problems(cfg: Any) -> list[tuple[str, str]]:
    """(field, why) for every setting of dataclass ``cfg`` that cannot work; empty if fine."""
    out = []
    for f in dataclasses.fields(cfg):
        check = f.metadata.get("check")
        if check is not None:
            why = check(f.name, getattr(cfg, f.name))
            if why is not None:
                out.append((f.name, why))
    cross = getattr(cfg, "cross_problems", None)
    if callable(cross):
        out.extend(cross())
    return out
