"""Checks of a config dataclass's settings: the bounds each field declares, and what only a
combination of fields can tell.

A field's bounds are declared once, on its type: ``Annotated[int, Range(1, 10_000)]`` or
``Len(..)`` (:mod:`dirl_cli.files.dataclass_yaml`). They are checked, located at the offending
value, while the YAML is read, and :func:`problems` checks them again on an instance built
in Python. What only a combination of fields can tell (``top <= directions``, the memory of
the networks) a dataclass says in ``cross_problems()``, which :func:`problems` runs too;
``dataclass_yaml.fill_checked`` (a file's settings) does both as it fills the dataclass and
turns the first problem into an error located at the field's key.
Learner, method and train/eval configs all go through it, so a new config dataclass gets
its checks by declaring them, never by writing another loader.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

from dirl_cli.files.dataclass_yaml import field_problems


def problems(cfg: Any) -> list[tuple[str, str]]:
    """(field, why) for every setting of dataclass ``cfg`` that cannot work; empty if fine."""
    out = field_problems(cfg)
    if isinstance(cfg, CrossChecked):
        out.extend(cfg.cross_problems())
    return out


@runtime_checkable
class CrossChecked(Protocol):
    """A config dataclass with checks that only a combination of its fields can tell."""

    def cross_problems(self) -> list[tuple[str, str]]:
        """(field, why) for every combination of settings that cannot work."""
        ...
