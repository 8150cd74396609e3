"""Render DOT text with the Graphviz ``dot`` program, when it is installed.

``dot`` writes the picture to its standard output; the bytes are then written to a
temporary file next to the target and renamed, so a failed render never leaves half a
picture behind. Every failure (no ``dot``, a bad file name, a Graphviz error, a hang) is a
:class:`~dirl_cli.core.errors.DirlError` with a message that says what to do.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

from dirl_cli.core.errors import DirlError

FORMATS = {".svg": "svg", ".png": "png", ".pdf": "pdf"}
TIMEOUT_S = 60

MISSING = (
    "--render needs the Graphviz `dot` program, which is not installed "
    "(Debian/Ubuntu: `apt-get install graphviz`; macOS: `brew install graphviz`); "
    "`dirl graph FILE --dot` prints the DOT text instead"
)


def render_dot(dot_text: str, out: Path) -> Path:
    """Render ``dot_text`` to ``out`` (.svg, .png or .pdf); returns ``out``."""
    out = Path(out)
    fmt = FORMATS.get(out.suffix.lower())
    if fmt is None:
        raise DirlError(f"{out}: --render needs a .svg, .png or .pdf file name")
    exe = shutil.which("dot")
    if exe is None:
        raise DirlError(MISSING)
    try:
        proc = subprocess.run(
            [exe, f"-T{fmt}"],
            input=dot_text.encode(),
            check=True,
            capture_output=True,
            timeout=TIMEOUT_S,
        )
    except subprocess.CalledProcessError as e:
        raise DirlError(f"Graphviz failed: {e.stderr.decode(errors='replace').strip()}") from None
    except subprocess.TimeoutExpired:
        raise DirlError(f"Graphviz did not finish within {TIMEOUT_S} s") from None
    except OSError as e:
        raise DirlError(f"cannot run Graphviz `{exe}`: {e.strerror}") from None
    _write(out, proc.stdout)
    return out


def _write(out: Path, data: bytes) -> None:
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")  # created with the usual permissions
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_bytes(data)
        os.replace(tmp, out)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise DirlError(f"{out}: cannot write ({e.strerror})") from None
