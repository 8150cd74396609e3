"""Help screens that read as words: ``RUN_DIR`` and ``FILE...`` rather than ``{run_dir}`` and
``<list[Path]>``, value options named by what they take (``N``, ``PATH``), flags with no type.

Typer's own labels are type names, which read as code. :class:`DirlTyper` builds every
command of ``dirl`` with :class:`DirlCommand` (and its groups with :class:`DirlGroup`), the
custom click command classes typer takes through ``cls=``: they name each parameter once,
when the command is made, through the parameters' ``metavar`` and the public methods click
calls for the usage line (``collect_usage_pieces``) and the ``--help`` option
(``get_help_option``).
"""

from __future__ import annotations

from typing import Any

import typer
from typer.core import TyperArgument, TyperCommand, TyperGroup

_WORDS = {
    "int": "N",
    "int range": "N",
    "float": "X",
    "float range": "X",
    "str": "TEXT",
    "path": "PATH",
    "file": "PATH",
    "directory": "PATH",
}


def _type_word(param: Any) -> str:
    try:
        label = param.display_type(None).strip("<>")
    except Exception:  # a type typer cannot label: keep a neutral word
        return "VALUE"
    if label.startswith("list["):
        label = label[5:-1]
    if "|" in label:  # a choice: its values
        return label.upper()
    return _WORDS.get(label.lower(), "VALUE")


class _WordArgument(TyperArgument):
    """An argument whose help row is its name alone (``RUN_DIR``, ``FILE...``): the name says
    what it takes, so the type column stays empty."""

    def display_type_rich(self, ctx):
        return None


def _argument_word(p: Any) -> str:
    return (p.metavar or p.name or "ARG").upper().rstrip(".") + ("..." if p.nargs != 1 else "")


def _name_params(params: list) -> None:
    """Give every argument and option a metavar in words (one already given is kept)."""
    for p in params:
        if isinstance(p, TyperArgument):
            p.metavar = _argument_word(p)
            if type(p) is TyperArgument:  # the same argument, with its type column left empty
                p.__class__ = _WordArgument
        elif getattr(p, "is_flag", False) or getattr(p, "count", False):
            p.metavar = ""
        elif p.metavar is None:
            p.metavar = _type_word(p)


class DirlCommand(TyperCommand):
    """A ``dirl`` command whose help names its parameters in words; its line in its group's
    list is the first paragraph of its help, as one line (rich wraps it)."""

    def __init__(self, *args: Any, params: list | None = None, **kwargs: Any) -> None:
        super().__init__(*args, params=params, **kwargs)
        _name_params(self.params)
        if self.short_help is None and self.help:
            self.short_help = " ".join(self.help.split("\n\n")[0].split())

    def get_help_option(self, ctx):
        opt = super().get_help_option(ctx)
        if opt is not None:
            opt.metavar = ""  # a flag
        return opt

    def collect_usage_pieces(self, ctx) -> list[str]:
        """``[OPTIONS] RUN_DIR``, ``[OPTIONS] [TASK]...``: arguments by their word, optional
        ones in brackets."""
        pieces = [self.options_metavar] if self.options_metavar else []
        for p in self.get_params(ctx):
            if isinstance(p, TyperArgument):
                pieces.append(p.metavar if p.required else f"[{p.metavar}]")
            else:
                pieces.extend(p.get_usage_pieces(ctx))
        return pieces


class DirlGroup(TyperGroup):
    """A ``dirl`` command group (``dirl``, ``dirl store``) whose help names its options in words."""

    def __init__(self, *args: Any, params: list | None = None, **kwargs: Any) -> None:
        super().__init__(*args, params=params, **kwargs)
        _name_params(self.params)

    def get_help_option(self, ctx):
        opt = super().get_help_option(ctx)
        if opt is not None:
            opt.metavar = ""
        return opt


class DirlTyper(typer.Typer):
    """A typer app whose commands are :class:`DirlCommand` and whose group is :class:`DirlGroup`
    (unless a ``cls=`` of their own is given)."""

    def __init__(self, *args: Any, cls: type | None = None, **kwargs: Any) -> None:
        super().__init__(*args, cls=cls or DirlGroup, **kwargs)

    def command(self, *args: Any, cls: type | None = None, **kwargs: Any):
        return super().command(*args, cls=cls or DirlCommand, **kwargs)


def prose(text: str) -> str:
    """``text`` as typer's rich help prints it as meant: each paragraph's lines joined into one
    (rich wraps it to the terminal), indented lines (examples) kept as lines, and square
    brackets (``dirl[ray]``) printed rather than read as rich markup."""
    from rich.markup import escape

    lines = text.strip("\n").split("\n")
    out = lines[:1]
    for line in lines[1:]:
        if line and out[-1] and not line[0].isspace() and not out[-1][0].isspace():
            out[-1] += " " + line
        else:
            out.append(line)
    return escape("\n".join(out))
