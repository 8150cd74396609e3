"""Every function, class, module and data name a docstring of dirl_cli cites
(``:func:`x```, ``:class:`~dirl_cli.a.B```, ``:mod:``, ``:data:``, ``:exc:``, and plain
``dirl_cli.a.b`` in backticks) exists: read from the source, nothing imported."""

from __future__ import annotations

import ast
import builtins
import importlib.util
import re
from functools import cache
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "dirl_cli"
ROLE = re.compile(r":(func|class|mod|data|exc|obj):`~?([A-Za-z_][\w.]*)(?:\(\))?`")
PLAIN = re.compile(r"(?<![:\w])``?(dirl_cli(?:\.[A-Za-z_]\w*)+)(?:\(\))?``?")


def _module_file(dotted: str) -> Path | None:
    rel = Path(*dotted.split("."))
    for p in (PKG.parent / rel.with_suffix(".py"), PKG.parent / rel / "__init__.py"):
        if p.is_file():
            return p
    return None


@cache
def _names(path: Path) -> dict[str, ast.AST | None]:
    """Top-level names of a module: defined (their node) or imported (None)."""
    out: dict[str, ast.AST | None] = {}
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            out[node.name] = node
        elif isinstance(node, ast.Assign | ast.AnnAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for t in targets:
                for n in ast.walk(t):
                    if isinstance(n, ast.Name):
                        out[n.id] = None
        elif isinstance(node, ast.Import | ast.ImportFrom):
            for a in node.names:
                out[(a.asname or a.name).split(".")[0]] = None
        elif isinstance(node, ast.If | ast.Try):  # TYPE_CHECKING blocks, optional imports
            for sub in ast.walk(node):
                if isinstance(sub, ast.ImportFrom | ast.Import):
                    for a in sub.names:
                        out[(a.asname or a.name).split(".")[0]] = None
                elif isinstance(sub, ast.FunctionDef | ast.ClassDef):
                    out[sub.name] = sub
    return out


def _class_names(node: ast.ClassDef) -> set[str]:
    names = set()
    for n in node.body:
        if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            names.add(n.name)
        elif isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name):
            names.add(n.target.id)
        elif isinstance(n, ast.Assign):
            names |= {t.id for t in n.targets if isinstance(t, ast.Name)}
    return names


def _in(path: Path, parts: list[str]) -> bool:
    names = _names(path)
    if not parts:
        return True
    if parts[0] not in names:
        return False
    node = names[parts[0]]
    if len(parts) == 1 or node is None:  # an imported name: its attributes are not followed
        return True
    return isinstance(node, ast.ClassDef) and parts[1] in _class_names(node)


def resolves(name: str, here: Path) -> bool:
    parts = name.split(".")
    if parts[0] == "dirl_cli":
        for i in range(len(parts), 0, -1):
            f = _module_file(".".join(parts[:i]))
            if f is not None:
                return _in(f, parts[i:])
        return False
    if _in(here, parts) or parts[0] in dir(builtins):
        return True
    return len(parts) > 1 and importlib.util.find_spec(parts[0]) is not None  # another library


def test_docstrings_name_what_exists():
    bad = []
    for path in sorted(PKG.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if not isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef):
                continue
            doc = ast.get_docstring(node) or ""
            for m in [*ROLE.finditer(doc), *PLAIN.finditer(doc)]:
                name = m[2] if m.re is ROLE else m[1]
                if not resolves(name, path):
                    bad.append(
                        f"{path.relative_to(PKG.parent)}:{getattr(node, 'lineno', 1)}: {m[0]}"
                    )
    assert not bad, "\n".join(bad)


def test_the_check_finds_a_name_that_does_not_exist():
    here = PKG / "store" / "edge_store.py"
    assert resolves("dirl_cli.methods.edges.edge_key", here)
    assert resolves("EdgeStore.records", here) and resolves("dirl_cli.store.keys.key_words", here)
    assert resolves("key_words", PKG / "store" / "keys.py") and not resolves("key_words", here)
    assert not resolves("edge_inputs", here)
    assert not resolves("dirl_cli.plotting.draw_rooms", here)
    assert resolves("dirl_cli.store.edge_store.EdgeStore.get", here)
    assert not resolves("dirl_cli.store.edge_store.EdgeStore.no_such_method", here)
