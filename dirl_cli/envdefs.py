"""Typed environment definitions, filled from the env files in ``envs/``.

Pure data (no numpy, gymnasium or mujoco); each number's bounds are ``Range``/``Len``
annotations checked at load time. ``dirl check`` validates against these without
building a simulator. The loader lives in :mod:`dirl_cli.config`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, Any

from dirl_cli.dataclass_yaml import Len, Range

_Count = Annotated[int, Range(0, 10_000, why="a grid has at most 10,000 rooms")]
_Room = tuple[_Count, _Count]
_Coord = Annotated[float, Range(-100.0, 100.0)]  # metres; Fetch's table is ~1 m across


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


@dataclass(frozen=True)
class FetchEnvDef:
    """gymnasium-robotics FetchPickAndPlace with named fixed goals (paper, "Case Study: Fetch")."""

    gym_id: str = "FetchPickAndPlace-v4"
    """The gymnasium-robotics environment id."""
    goals: Annotated[dict[str, tuple[_Coord, _Coord, _Coord]], Len(0, 1000)] = field(
        default_factory=dict
    )
    """Fixed goal points usable as ``ObjAt(name)``."""
    goal_eps: dict[str, Annotated[float, Range(0.0, 100.0, open_lo=True)]] = field(
        default_factory=dict
    )
    """Per-goal tolerance of ``ObjAt(name)`` (default 0.05)."""
    kind: str = "fetch"
    name: str = "fetch"


@dataclass(frozen=True)
class GymnasiumEnvDef:
    """Any gymnasium environment plus a module registering its atomic predicates."""

    env_id: str
    """A registered gymnasium id, or ``module:Class``."""
    kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments passed to ``gymnasium.make`` (or the class)."""
    predicates: str = ""
    """Python module that registers the env's atomic predicates (optional with ``atoms``)."""
    atoms: Any = None
    """Declarative atomic predicates: name -> ``ball``/``box``/``halfspace``/``not``/``all``/
    ``any`` over named observation coordinates (:mod:`dirl_cli.predicates.declarative`)."""
    observation: Any = None
    """Which parts of the observation dirl sees, in order: ``[{key, index, names}, ...]``
    (:mod:`dirl_cli.envs.wrappers`); a Dict observation without it is flattened whole."""
    wrappers: Any = ()
    """gymnasium wrappers by name, innermost first: ``[{name: TimeLimit, max_episode_steps: 100}]``."""
    reset_options: dict[str, Any] = field(default_factory=dict)
    """``options`` passed to every ``reset`` (e.g. PointMaze's ``reset_cell``)."""
    state: str = "auto"
    """How states are saved: ``auto`` (the predicates module's or the env's
    get_state/set_state, else MuJoCo's physics state, else replay), ``mujoco``,
    ``methods`` or ``replay``."""
    state_attributes: tuple[str, ...] | None = None
    """With MuJoCo states: the unwrapped env's attributes saved beside the physics (default:
    its numeric numpy arrays, e.g. a maze's ``goal``)."""
    pool: Annotated[int, Range(1, 4096)] = 16
    """Env copies built at most when states can be restored (more rollouts share them)."""
    plot: Any = None
    """``{x: DIM, y: DIM}``: the two observation coordinates pictures draw."""
    derived: Any = None
    """Derived coordinates: name -> an arithmetic expression over the observation's named
    coordinates (``tip: -c1 - (c1*c2 - s1*s2)``), usable in ``atoms`` like a coordinate
    (:mod:`dirl_cli.predicates.derived`)."""
    walls: Any = None
    """Walls over two observation coordinates: ``{dims: [x, y], maze: env | [[1, 0, ...]],
    cell, boxes: [{low, high}, ...]}`` (:mod:`dirl_cli.envs.gym_walls`)."""
    kind: str = "gymnasium"
    name: str = "gymnasium"


OPTIONAL_FIELDS = ("derived", "walls")
"""Fields of :class:`GymnasiumEnvDef` added after worlds were first stored: one left out
(None) is not part of a world's identity, so the edges stored before them keep their keys."""

EnvDef = RoomsEnvDef | FetchEnvDef | GymnasiumEnvDef
