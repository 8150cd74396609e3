"""See a world before training: a text map of a rooms layout, with a spec's regions.

``dirl show`` prints :func:`rooms_map`; pictures are in :mod:`dirl_cli.worldplot`. Pure
geometry from the env definition: no simulator is built, numpy only through
:class:`~dirl_cli.envs.rooms.RoomsWorld`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from dirl_cli.envs.rooms.envdef import RoomsEnvDef

Room = tuple[int, int]
CELL = 11  # characters inside a room, across


@dataclass
class RoomMarks:
    """What a task says about the rooms: vertex labels of reach regions, avoided rooms."""

    reach: dict[Room, list[str]] = field(default_factory=dict)
    """Room -> labels of the graph vertices whose region is (or contains) reach(room)."""
    avoid: set[Room] = field(default_factory=set)
    """Rooms some predicate of the spec avoids."""


def task_marks(task, graph) -> RoomMarks:
    """The reach regions of ``graph``'s vertices and the rooms the spec avoids."""
    from dirl_cli.spec.ast import atoms

    marks = RoomMarks()
    for v in graph.vertices:
        if v.id == graph.initial:
            continue
        for a in atoms(v.region):
            if a.name == "reach" and len(a.args) == 2:
                room = (int(a.args[0]), int(a.args[1]))
                marks.reach.setdefault(room, []).append(f"u{v.id}")
    for a in atoms(task.spec):
        if a.name == "avoid" and len(a.args) == 2:
            marks.avoid.add((int(a.args[0]), int(a.args[1])))
    return marks


def _centre(text: str) -> str:
    return text[:CELL].center(CELL)


def rooms_map(envdef: RoomsEnvDef, marks: RoomMarks | None = None) -> str:
    """A text floor plan: top row first, ``| |`` and ``---`` walls with gaps at open doors."""
    from dirl_cli.envs.rooms.sim import RoomsWorld

    world = RoomsWorld(envdef)
    marks = marks or RoomMarks()
    rows, cols = world.rows, world.cols
    obstacles = {tuple(int(x) for x in o) for o in envdef.obstacles}
    start = world.start_room
    half = (CELL - 3) // 2

    def hwall(r: int) -> str:  # the wall above row r (r = rows - 1: the outer wall)
        out = "+"
        for c in range(cols):
            if r + 1 < rows and world.door_open((r, c), (r + 1, c)):
                out += "-" * half + "   " + "-" * (CELL - 3 - half)
            else:
                out += "-" * CELL
            out += "+"
        return out

    lines = [hwall(rows - 1)]
    for r in range(rows - 1, -1, -1):
        cells = []
        for c in range(cols):
            room = (r, c)
            tags = []
            if room == start:
                tags.append("start")
            if room in obstacles:
                tags.append("#obst")
            if room in marks.avoid and room not in obstacles:
                tags.append("avoid")
            cells.append([f"({r}, {c})", " ".join(tags), " ".join(marks.reach.get(room, []))])
        for k in range(3):
            line = "|"
            for c in range(cols):
                line += _centre(cells[c][k])
                if c + 1 < cols and k == 1 and world.door_open((r, c), (r, c + 1)):
                    line += " "
                else:
                    line += "|"
            lines.append(line)
        lines.append(hwall(r - 1) if r > 0 else "+" + ("-" * CELL + "+") * cols)
    return "\n".join(lines)


def legend(marks: RoomMarks | None, regions: Mapping[str, str] | None = None) -> str:
    """What the map's marks mean, and each vertex's region in words."""
    text = (
        "room (row, col), (0, 0) bottom-left; a gap in a wall is an open door; start: the "
        "episodes' start room; #obst: an obstacle box; avoid: a room the spec avoids"
    )
    if marks is not None and marks.reach:
        text += "; uN: graph vertex N's region (reach of that room's centre box)"
    if regions:
        text += "\n" + "\n".join(f"  {k}: {v}" for k, v in regions.items())
    return text
