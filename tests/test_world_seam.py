"""The world seam: no module outside a kind's own package knows the kind.

The rule, checked on the syntax tree of every module of ``dirl_cli`` outside
``dirl_cli/envs/rooms/`` and the kind table ``dirl_cli/envs/registry.py`` (where kind names
and the modules of each kind are data):

* no import of a rooms module, and no string naming one (``dirl_cli.envs.rooms...``);
* no identifier, attribute, argument, keyword or imported name containing ``room``;
* no string constant equal to an env kind's name (``rooms``, ``fetch``, ``gymnasium``, any
  key of ``ENV_KINDS``) compared with something (``==``, ``!=``, ``in``), used as a
  subscript or as a dict key: a consumer asks for an ability
  (:func:`dirl_cli.envs.abilities.get`), never for the kind.

Docstrings, comments and the prose of messages may mention rooms as an example.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

from dirl_cli.envs.registry import ENV_KINDS

PACKAGE = Path(__file__).resolve().parents[1] / "dirl_cli"
OWN = PACKAGE / "envs" / "rooms"
TABLE = PACKAGE / "envs" / "registry.py"
ROOMS_MODULE = re.compile(r"\bdirl_cli\.envs\.rooms\b")
ROOM_NAME = re.compile("room", re.IGNORECASE)


def _names(node: ast.AST) -> list[str]:
    if isinstance(node, ast.Name):
        return [node.id]
    if isinstance(node, ast.Attribute):
        return [node.attr]
    if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
        return [node.name]
    if isinstance(node, ast.arg):
        return [node.arg]
    if isinstance(node, ast.keyword):
        return [node.arg or ""]
    if isinstance(node, ast.alias):
        return [node.name, node.asname or ""]
    if isinstance(node, ast.ImportFrom):
        return [node.module or ""]
    return []


def _kind_strings(node: ast.AST, kinds: set[str]) -> list[ast.Constant]:
    """String constants equal to a kind name where they stand for the kind."""
    places: list[ast.AST] = []
    if isinstance(node, ast.Compare):
        places = [node.left, *node.comparators]
    elif isinstance(node, ast.Subscript):
        places = [node.slice]
    elif isinstance(node, ast.Dict):
        places = [k for k in node.keys if k is not None]
    out = []
    for place in places:
        for sub in ast.walk(place):
            if isinstance(sub, ast.Constant) and isinstance(sub.value, str) and sub.value in kinds:
                out.append(sub)
    return out


def violations(source: str, where: str, kinds: set[str]) -> list[str]:
    """Every place ``source`` names the rooms kind in code, or compares with a kind name."""
    tree = ast.parse(source, where)
    prose = {  # docstrings, of modules, classes, functions and attributes: bare strings
        id(n.value)
        for n in ast.walk(tree)
        if isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant)
    }
    out = []
    for node in ast.walk(tree):
        line = getattr(node, "lineno", 0)
        for name in _names(node):
            if ROOM_NAME.search(name) or ROOMS_MODULE.search(name.replace("/", ".")):
                out.append(f"{where}:{line}: names `{name}`")
        if isinstance(node, ast.Import):
            out += [
                f"{where}:{line}: imports `{a.name}`"
                for a in node.names
                if ROOMS_MODULE.search(a.name)
            ]
        if (
            isinstance(node, ast.Constant)
            and isinstance(node.value, str)
            and id(node) not in prose
            and ROOMS_MODULE.search(node.value)
        ):
            out.append(f"{where}:{line}: names module `{node.value[:60]}`")
        out += [
            f"{where}:{c.lineno}: kind name {c.value!r} in code" for c in _kind_strings(node, kinds)
        ]
    return out


def test_no_module_outside_the_rooms_package_names_rooms():
    kinds = set(ENV_KINDS)
    found = []
    for f in sorted(PACKAGE.rglob("*.py")):
        if OWN in f.parents or f == TABLE:
            continue
        found += violations(
            f.read_text(encoding="utf-8"), str(f.relative_to(PACKAGE.parent)), kinds
        )
    assert not found, "\n".join(found)


def test_the_rule_catches_each_way_of_naming_a_kind():
    kinds = {"rooms", "fetch"}
    bad = {
        "from dirl_cli.envs.rooms.sim import RoomsSim": 2,  # the module and the class
        "import dirl_cli.envs.rooms.route": 1,
        "x = isinstance(sim, RoomsSim)": 1,
        "x = sim.world.room_of(s)": 1,
        "def f(room): pass": 1,
        "x = env.kind == 'rooms'": 1,
        "x = env.kind in ('fetch', 'other')": 1,
        "x = TABLE['rooms']": 1,
        "x = {'rooms': 1}": 1,
        "x = _load('dirl_cli.envs.rooms.sim:RoomsSim')": 1,
    }
    for src, n in bad.items():
        assert len(violations(src, "t.py", kinds)) >= n, src
    ok = (
        '"""Rooms, e.g. :mod:`dirl_cli.envs.rooms.sim`."""\n# the rooms world\n'
        'raise ValueError("draws the rooms")\nx = "rooms9"\n'
    )
    assert violations(ok, "t.py", kinds) == []
