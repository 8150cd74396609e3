"""The rooms world's env definition: pure data, filled from a `kind: rooms` env file."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from dirl_cli.dataclass_yaml import Len, Range

_Count = Annotated[int, Range(0, 10_000, why="a grid has at most 10,000 rooms")]
_Room = tuple[_Count, _Count]


@dataclass(frozen=True)
class RoomsEnvDef:
    """A grid of rooms joined by doors (paper, appendix "Case Study: Rooms Environment")."""

    grid: tuple[_Count, _Count]
    """(rows, cols) of rooms; room (0, 0) is the bottom-left one."""
    blocked_doors: Annotated[
        tuple[tuple[_Room, _Room], ...], Len(0, 20_000, why="a 100 x 100 grid has 19,800 doors")
    ] = ()
    """Closed doors, each a pair of adjacent rooms; every other door is open."""
    start_room: _Room = (0, 0)
    """Episodes start uniformly in the centre box of this room."""
    room_size: Annotated[float, Range(0.0, 1e6, open_lo=True)] = 8.0
    """Side of a room's free square."""
    wall: Annotated[float, Range(0.0, 1e6, open_lo=True)] = 2.0
    """Thickness of the walls between rooms (the grid period is room_size + wall)."""
    door: tuple[Annotated[float, Range(0.0, 1e6)], Annotated[float, Range(0.0, 1e6)]] = (3.0, 5.0)
    """Door span, as offsets along the wall from the room's corner."""
    obstacles: Annotated[
        tuple[_Room, ...], Len(0, 10_000, why="a grid has at most 10,000 rooms")
    ] = ()
    """Rooms whose centre box is drawn as an obstacle in pictures (no effect on dynamics)."""
    kind: str = "rooms"
    name: str = "rooms"

    @property
    def period(self) -> float:
        return self.room_size + self.wall

    def centre_box(self, room: tuple[int, int]) -> tuple[tuple[float, float], tuple[float, float]]:
        """The 2 x 2 centre box of ``room``, ``(low, high)``: its corner plus
        ``room_size/2 -/+ 1`` per axis. Pure geometry: the room is not checked against the grid.
        """
        half = float(self.room_size) / 2.0
        corner = [float(self.period) * float(int(x)) for x in room]
        low = (corner[0] + (half - 1.0), corner[1] + (half - 1.0))
        high = (corner[0] + (half + 1.0), corner[1] + (half + 1.0))
        return low, high
