"""Optional extras: whether one is importable, and the one line saying how to get it.

The core install leaves out matplotlib (``plot``: pictures), onnx (``onnx``: ONNX export),
ray (``ray``: the Ray sweep backend), tensorboard (``tensorboard``: ``--tensorboard``
event files) and mujoco with gymnasium-robotics (``fetch``: the
Fetch arm). A command that needs one asks :func:`missing` before it does anything, and
either refuses in one line (the user asked for that extra's output) or skips the part
that needs it with a note (plots at the end of ``dirl sweep`` and ``dirl compare``).
An extra counts as there only when it imports: :func:`missing` asks ``find_spec`` first
(nothing is imported for an extra that is not installed), then imports the module, guarded
and once per process, so an installed extra that is broken (a matplotlib built for another
numpy) is the same one line as a missing one, naming the import's error, never a traceback
at the end of a command.
"""

from __future__ import annotations

from importlib.util import find_spec

EXTRA_OF = {
    "matplotlib": "plot",
    "onnx": "onnx",
    "onnxruntime": "onnx",
    "ray": "ray",
    "mujoco": "fetch",
    "gymnasium_robotics": "fetch",
    "tensorboard": "tensorboard",
}
"""The pip extra that brings each optional module."""


_PROBLEM: dict[str, str] = {}
"""Each module asked about in this process: "" (it imports), or why it is not there."""


def problem(module: str) -> str:
    """ "" when ``module`` imports; else "not installed" or "installed but does not import
    (ERROR)": ``find_spec`` (nothing imported for a module that is not there), then a
    guarded import, once per process."""
    try:
        found = find_spec(module) is not None
    except (ImportError, ValueError):  # a parent package missing, a refusing finder
        found = False
    if not found:
        return "not installed"
    if module not in _PROBLEM:
        why = ""
        if found:
            import importlib

            try:
                importlib.import_module(module)
            except Exception as e:
                text = " ".join(str(e).split())[:160]
                why = f"installed but does not import ({type(e).__name__}: {text})"
        _PROBLEM[module] = why
    return _PROBLEM[module]


def missing(*modules: str) -> list[str]:
    """The modules of ``modules`` that are not installed, that an import hook refuses, or
    that are installed but fail to import (:func:`problem` says which)."""
    return [m for m in modules if problem(m)]


def why_missing(modules: list[str]) -> str:
    """``matplotlib is not installed`` / ``... is installed but does not import (...)``."""
    return "; ".join(f"{m} is {problem(m) or 'not installed'}" for m in modules)


def install_hint(modules: list[str]) -> str:
    """``pip install "dirl[EXTRA]"`` for the extras that bring ``modules``."""
    extras = sorted({EXTRA_OF.get(m, m) for m in modules})
    return " ".join(f'pip install "dirl[{e}]"' for e in extras)


def plots_skipped(what: str = "plots") -> str | None:
    """One line saying that ``what`` were skipped and how to get them; None when
    matplotlib is installed."""
    gone = missing("matplotlib")
    if not gone:
        return None
    return f"{what} skipped: {why_missing(gone)}; {install_hint(gone)} draws them"
