"""Typed environment definitions, filled from the env files in ``envs/``.

Pure data (no numpy, gymnasium or mujoco); each number's bounds are ``Range``/``Len``
annotations checked at load time, and each field whose strings name Python code says so
(:func:`~dirl_cli.core.codefields.code_field`). A kind with its own package keeps its
definition there (rooms); :class:`EnvDef` is what every kind's definition has. ``dirl check`` validates against these without
building a simulator. The loader lives in :mod:`dirl_cli.task.config`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, Any, Protocol

from dirl_cli.core.codefields import code_field
from dirl_cli.files.dataclass_yaml import Len, Range

_Coord = Annotated[float, Range(-100.0, 100.0)]  # metres; Fetch's table is ~1 m across


@dataclass(frozen=True)
class FetchEnvDef:
    """gymnasium-robotics FetchPickAndPlace with named fixed goals (paper, "Case Study: Fetch")."""

    gym_id: str = code_field("id", default="FetchPickAndPlace-v4")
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

    env_id: str = code_field("id")
    """A registered gymnasium id, or ``module:Class``."""
    kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments passed to ``gymnasium.make`` (or the class)."""
    predicates: str = code_field(default="")
    """Python module that registers the env's atomic predicates (optional with ``atoms``)."""
    atoms: Any = None
    """Declarative atomic predicates: name -> ``ball``/``box``/``halfspace``/``not``/``all``/
    ``any`` over named observation coordinates (:mod:`dirl_cli.predicates.declarative`)."""
    observation: Any = None
    """Which parts of the observation dirl sees, in order: ``[{key, index, names}, ...]``
    (:mod:`dirl_cli.envs.wrappers`); a Dict observation without it is flattened whole."""
    wrappers: Any = code_field(default=())  # noqa: RUF009 (a field with metadata)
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


class EnvDef(Protocol):
    """What every env kind's definition dataclass has (the kinds and their definitions:
    :data:`dirl_cli.envs.registry.ENV_KINDS`)."""

    kind: str
    """The env kind, a key of ``ENV_KINDS``."""
    name: str
    """The world's name (its env file's stem unless the file says)."""
