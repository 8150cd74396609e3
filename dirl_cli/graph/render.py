"""Render DOT text with the Graphviz ``dot`` program, when it is installed."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from dirl_cli.errors import DirlError

FORMATS = {".svg": "svg", ".png": "png", ".pdf": "pdf"}


def render_dot(dot_text: str, out: Path) -> None:
    fmt = FORMATS.get(out.suffix.lower())
    if fmt is None:
        raise DirlError(f"{out}: --render needs a .svg, .png or .pdf file name")
    exe = shutil.which("dot")
    if exe is None:
        raise DirlError(
            "--render needs the Graphviz `dot` program, which is not installed "
            "(Debian/Ubuntu: `apt-get install graphviz`; macOS: `brew install graphviz`); "
            "`dirl graph FILE --dot` prints the DOT text instead"
        )
    try:
        subprocess.run([exe, f"-T{fmt}", "-o", str(out)], input=dot_text.encode(), check=True,
                       capture_output=True, timeout=60)
    except subprocess.CalledProcessError as e:
        raise DirlError(f"Graphviz failed: {e.stderr.decode(errors='replace').strip()}") from None
