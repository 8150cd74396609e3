"""Which fields of an env definition name Python code, declared beside the fields.

An env-definition dataclass marks such a field with :func:`code_field`; the trust check
(:mod:`dirl_cli.integrity`) reads :func:`code_fields`, so a new env kind whose field names
code is covered without a table to edit. Pure data: imports nothing of dirl.
"""

from __future__ import annotations

import dataclasses
from typing import Any

CODE = "dirl_names_code"
"""The field-metadata key of a field whose strings name Python code."""


def code_field(what: str = "module", **kw: Any) -> Any:
    """A dataclass field whose strings name code: ``what`` is ``"module"`` (a module or
    ``module:callable``, at any depth below the field) or ``"id"`` (a registered id that
    names a module only with a ``module:`` part, as gymnasium's ``module:Env-v0``).
    Other keyword arguments go to :func:`dataclasses.field`."""
    if what not in ("module", "id"):
        raise ValueError(f"code_field what= must be 'module' or 'id', not {what!r}")
    meta = {**kw.pop("metadata", {}), CODE: what}
    return dataclasses.field(metadata=meta, **kw)


def code_fields(cls: type) -> dict[str, str]:
    """Field name -> ``"module"`` or ``"id"`` for every field of the dataclass ``cls``
    declared with :func:`code_field`."""
    return {f.name: f.metadata[CODE] for f in dataclasses.fields(cls) if CODE in f.metadata}


__all__ = ["CODE", "code_field", "code_fields"]
