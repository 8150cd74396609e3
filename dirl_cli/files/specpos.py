"""Positions in a spec written inside a YAML file: AST positions (line, col in the spec
text) mapped back to the file's own lines and columns, so errors point into the file."""

from __future__ import annotations

from dirl_cli.files.yamlio import Located
from dirl_cli.spec.ast import rebuild


def spec_origin(loc: Located, keys: tuple, text: str):
    """Map (line, col) inside a spec string of a YAML value back to the YAML file."""
    file_lines = loc.text.splitlines()
    vline, vcol = loc.where(*keys)
    spec_lines = text.splitlines() or [""]
    starts: list[tuple[int, int] | None] = []
    search_from = (vline or 1) - 1
    for sl in spec_lines:
        found = None
        probe = sl.strip()
        for fi in range(search_from, len(file_lines)):
            hay = file_lines[fi]
            lo = (vcol - 1) if (fi == (vline or 1) - 1 and vcol) else 0
            idx = hay.find(sl, lo) if sl else -1
            if idx < 0 and probe:
                idx2 = hay.find(probe, lo)
                if idx2 >= 0:
                    idx = idx2 - (len(sl) - len(sl.lstrip()))
            if idx >= 0:
                found = (fi + 1, idx)
                search_from = fi + 1
                break
        starts.append(found)

    def origin(line: int, col: int):
        k = line - 1
        if 0 <= k < len(starts) and starts[k] is not None:
            fl, off = starts[k]
            return str(loc.path), fl, off + col, loc.text
        return str(loc.path), vline, vcol, loc.text

    return origin


def relocate(node, origin):
    """Rewrite every AST position from spec-text coordinates to file coordinates."""

    def pos(n):
        if n.line is None:
            return {"line": None, "col": None}
        _, line, col, _ = origin(n.line, n.col or 1)
        return {"line": line, "col": col}

    return rebuild(node, pos=pos)
