"""Optional extras: whether one is importable, and the one line saying how to get it.

The core install leaves out matplotlib (``plot``: pictures), onnx (``onnx``: ONNX export),
ray (``ray``: the Ray sweep backend), tensorboard (``tensorboard``: ``--tensorboard``
event files) and mujoco with gymnasium-robotics (``fetch``: the
Fetch arm). A command that needs one asks :func:`missing` before it does anything, and
either refuses in one line (the user asked for that extra's output) or skips the part
that needs it with a note (plots at the end of ``dirl sweep`` and ``dirl compare``).
Nothing is imported to find out.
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


def missing(*modules: str) -> list[str]:
    """The modules of ``modules`` that are not installed (or that an import hook refuses)."""
    out = []
    for m in modules:
        try:
            found = find_spec(m) is not None
        except (ImportError, ValueError):  # a parent package missing, a refusing finder
            found = False
        if not found:
            out.append(m)
    return out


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
    return f"{what} skipped: matplotlib is not installed; {install_hint(gone)} draws them"

