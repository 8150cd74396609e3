"""Help screens that read as words: ``RUN_DIR`` and ``FILE...`` rather than ``{run_dir}`` and
``<list[Path]>``, value options named by what they take (``N``, ``PATH``), flags with no type.

Applied to the click command tree typer builds, before each run (typer's own labels are
type names, which read as code).
"""

from __future__ import annotations

from typing import Any

_WORDS = {"int": "N", "float": "X", "str": "TEXT", "path": "PATH", "bool": ""}


def _type_word(param: Any) -> str:
    try:
        label = param.display_type(None).strip("<>")
    except Exception:  # a type typer cannot label: keep a neutral word
        return "VALUE"
    if label.startswith("list["):
        label = label[5:-1]
    if "|" in label:
        return label.upper()
    return _WORDS.get(label.lower(), "PATH" if label.lower() in ("file", "directory") else "VALUE")


def polish(cmd: Any) -> Any:
    """Give every argument and option of ``cmd`` (and its subcommands) a metavar in words."""
    for sub in getattr(cmd, "commands", {}).values():
        polish(sub)
    if not getattr(cmd, "_dirl_polished", False):  # --help is made per call, outside params
        make_help = cmd.get_help_option

        def get_help_option(ctx, make_help=make_help):
            opt = make_help(ctx)
            if opt is not None:
                opt.metavar = ""
            return opt

        cmd.get_help_option = get_help_option
        cmd._dirl_polished = True
    for p in cmd.params:
        if getattr(p, "param_type_name", "") == "argument":
            word = (p.metavar or p.name or "ARG").upper().rstrip(".")
            many = "..." if p.nargs != 1 else ""
            p.metavar = word + many
            usage = p.metavar if p.required else f"[{p.metavar}]"
            p._usage_display_name = lambda usage=usage: usage
            p.display_type_rich = lambda ctx: None
        elif getattr(p, "is_flag", False) or getattr(p, "count", False):
            p.metavar = ""
        elif p.metavar is None:
            p.metavar = _type_word(p)
    return cmd
