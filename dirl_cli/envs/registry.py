"""Environment kinds: one table, :data:`ENV_KINDS`, of what dirl knows about each ``kind:``
of an env file: its definition dataclass, its simulator and predicates (imported only when
used), the pip extra its simulator needs, its checks and its measured default settings.
The env file loader, the binder, ``dirl check``, ``dirl init`` and the task defaults read
this table; adding a kind is one entry here plus its files.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from dirl_cli.core.errors import DirlError
from dirl_cli.core.registry import _load  # `module:attr` -> the object, as for methods and learners
from dirl_cli.envs.defs import EnvDef, FetchEnvDef, GymnasiumEnvDef
from dirl_cli.envs.rooms.envdef import RoomsEnvDef
from dirl_cli.predicates import PredicateRegistry


@dataclass(frozen=True)
class EnvKind:
    """What one env kind is made of (``module:attr`` references, imported when used)."""

    definition: type
    """The dataclass an env file of this kind fills (:mod:`dirl_cli.envs.defs`)."""
    sim: str
    """The simulator: called as ``sim(env, **kwargs)``, a :class:`~dirl_cli.envs.base.VecSim`."""
    predicates: str
    """The atomic predicates: a :class:`~dirl_cli.predicates.PredicateRegistry`, or a function
    of the env definition that returns one (predicates the env file names)."""
    check_file: str | None = None
    """Light checks when the env file is read, ``check(defn, loc)``: no simulator built."""
    check_built: str | None = None
    """What only building the environment shows (``dirl check``), ``check(defn, loc)``."""
    extra: tuple[str, tuple[str, ...], str] | None = None
    """(the pip extra that brings the simulator, the modules it needs, why)."""
    train: dict[str, Any] = field(default_factory=dict)
    """Measured ``train:`` settings of a task that leaves them out (docs/benchmarks.md)."""
    learners: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Measured ``train.<learner>`` settings per learner, under the file's own."""
    plot_run: str | None = None
    """How ``dirl eval --plot`` draws a run's sampled rollouts: ``plot(run, result,
    indices, edge labels, title, out, satisfied) -> out``; None: not supported."""
    abilities: dict[str, str] = field(default_factory=dict)
    """The world abilities the kind declares (:mod:`dirl_cli.envs.abilities`): an ability's
    class name -> a factory ``module:attr`` called with the env definition, returning the
    implementation or None where that definition lacks it."""
    libraries: tuple[str, ...] = ()
    """Distributions whose versions are part of the world's identity (edge-store keys)."""
    hint: str = ""
    """A line ``dirl init`` writes about the kind's predicates ("" for none)."""
    paper: dict[str, Any] = field(default_factory=dict)
    """The DiRL paper's settings where they differ, for reference only (never applied)."""


SIMULATOR_LIBRARIES = ("gymnasium", "gymnasium-robotics", "mujoco")
"""The distributions a gymnasium or MuJoCo world's identity records the versions of."""

ENV_KINDS: dict[str, EnvKind] = {
    "rooms": EnvKind(
        RoomsEnvDef,
        sim="dirl_cli.envs.rooms.sim:RoomsSim",
        predicates="dirl_cli.envs.rooms.predicates:REGISTRY",
        check_file="dirl_cli.envs.rooms.abilities:check_file",
        # every shipped rooms task and the benchmark grid (k = 30000 is a cap: ARS stops an
        # edge once it is solved); step size 1.0, not the paper's 0.3. The paper's 30
        # directions, top 15, stay the default: the shipped (paper's) tasks set 12, top 6 in
        # their files (1.9x fewer env steps on 9-rooms phi5), but on generated families of
        # unseen tasks 12 lost 3 of 105 runs that 30 passed (docs/benchmarks.md, "Fewer env
        # steps")
        # route_horizon: an edge whose route needs more steps gets them (off in a task that
        # sets steps_per_edge, e.g. every shipped one: defaults.with_defaults)
        train={"algo": "ars", "episodes_per_edge": 30000, "steps_per_edge": 21, "estimate_episodes": 500,
               "route_horizon": True},
        learners={"ars": {"step_size": 1.0, "directions": 30, "top": 15, "noise": 0.05}},
        plot_run="dirl_cli.envs.rooms.plots:plot_rooms_run",
        abilities=dict.fromkeys(
            ("RouteShaping", "Reachability", "RouteLength", "RegionSampling", "RegionEmptiness", "TextMap",
             "WorldPicture", "TimeScale", "ValueBound", "EdgeAdvice"),
            "dirl_cli.envs.rooms.abilities:of",
        ),
        hint="# predicates: reach(row, col), avoid(row, col); room (0, 0) is bottom-left.",
        paper={
            "algo": "ars",
            "steps_per_edge": 20,  # its code runs 21
            "ars": {"step_size": 0.3, "directions": 30, "top": 15, "noise": 0.05},
            "episodes_per_edge": "3000..30000 (9 rooms), 6000..72000 (16 rooms)",
        },
    ),
    "fetch": EnvKind(
        FetchEnvDef,
        sim="dirl_cli.envs.fetch:FetchSim",
        predicates="dirl_cli.predicates.fetch:REGISTRY",
        extra=("fetch", ("mujoco", "gymnasium_robotics"), "the Fetch arm needs MuJoCo"),
        # TD3 at the paper's largest k, 40-step edges, 1000-rollout estimates (the shipped
        # Fetch tasks); TD3Config's own defaults are the measured Fetch settings
        train={"algo": "td3", "episodes_per_edge": 4000, "steps_per_edge": 40, "estimate_episodes": 1000},
        learners={"td3": {}},
        plot_run="dirl_cli.plots.trajectories:plot_fetch_run",
        abilities={"WorldPicture": "dirl_cli.plots.world:FetchPicture",
                   "TimeScale": "dirl_cli.envs.fetch:FetchTimeScale"},
        libraries=SIMULATOR_LIBRARIES,
        paper={"algo": "td3", "episodes_per_edge": "1000, 2000, 4000"},
    ),
    "gymnasium": EnvKind(
        GymnasiumEnvDef,
        sim="dirl_cli.envs.gymnasium_env:GymnasiumSim",
        predicates="dirl_cli.envs.gymnasium_env:predicate_registry",
        check_file="dirl_cli.envs.registry:check_gymnasium_def",
        check_built="dirl_cli.envs.gymnasium_env:check_envdef",
        plot_run="dirl_cli.plots.trajectories:plot_gymnasium_run",
        libraries=SIMULATOR_LIBRARIES,
        # ARS step 1.0, as for the rooms worlds: measured on Acrobot (0.924 at 0.3 in 4.7 M
        # env steps, 0.999 at 1.0 in 0.47 M) and PointMaze U (docs/benchmarks.md, issue 27);
        # steps_per_edge: the world's own time scale (TimeScale); the rest TrainConfig's.
        # plateau_floor 0.95: the plateau rule stops no edge whose training success is
        # below 0.95 while budget is left (at ARS's 0.5 it stopped PointMaze and Acrobot
        # edges at 0.93-0.94 with 119-200 iterations left: docs/benchmarks.md, issue 27)
        # route_horizon: a world with walls knows its routes (RouteLength): an edge whose
        # route needs more steps than steps_per_edge gets them
        train={"route_horizon": True},
        learners={"ars": {"step_size": 1.0, "plateau_floor": 0.95}},
        abilities={
            "WorldPicture": "dirl_cli.plots.world:GymnasiumPicture",
            "RegionEmptiness": "dirl_cli.envs.gym_abilities:emptiness",
            "EmptinessReason": "dirl_cli.envs.gym_abilities:emptiness",
            "TimeScale": "dirl_cli.envs.gym_abilities:time_scale",
            "AtomScales": "dirl_cli.envs.gym_abilities:atom_scales",
            "RouteShaping": "dirl_cli.envs.gym_abilities:route",
            "Reachability": "dirl_cli.envs.gym_abilities:reachability",
            "RouteLength": "dirl_cli.envs.gym_abilities:routes",
            "RegionPoints": "dirl_cli.envs.gym_abilities:routes",
            "EdgeAdvice": "dirl_cli.envs.gym_abilities:routes",
        },
    ),
}  # fmt: skip


def env_kind(env: EnvDef | str) -> EnvKind:
    """The table entry of an env definition (or of a kind name known to be in the table)."""
    return ENV_KINDS[env if isinstance(env, str) else env.kind]


def require_extra(kind: str) -> None:
    """A one-line error naming the pip extra when an env kind's simulator is not installed."""
    extra = ENV_KINDS[kind].extra if kind in ENV_KINDS else None
    if extra is None:
        return
    name, modules, why = extra
    from dirl_cli.core.extras import missing as not_installed
    from dirl_cli.core.extras import problem

    missing = not_installed(*modules)
    if missing:
        names = " and ".join(m.replace("_", "-") for m in missing)
        broken = [problem(m) for m in missing if problem(m) != "not installed"]
        state = f"{'is' if len(missing) == 1 else 'are'} {broken[0]}" if broken else "not installed"
        raise DirlError(
            f'{why}: {names} {state}; install the extra with: pip install "dirl[{name}]"'
        )


def predicate_registry(env: EnvDef) -> PredicateRegistry:
    """The atomic predicates an environment understands."""
    found = _load(env_kind(env).predicates)
    return found if isinstance(found, PredicateRegistry) else found(env)


def make_sim(env: EnvDef, **kwargs: Any):
    """A :class:`~dirl_cli.envs.base.VecSim` for the environment."""
    require_extra(env.kind)
    return _load(env_kind(env).sim)(env, **kwargs)


def check_env_file(env: EnvDef, loc) -> None:
    """The kind's light checks of a definition just read from ``loc`` (no simulator built)."""
    ref = env_kind(env).check_file
    if ref is not None:
        _load(ref)(env, loc)


def run_plotter(env: EnvDef) -> Any:
    """The kind's ``plot_run`` function (imported now), or None when it has none."""
    ref = env_kind(env).plot_run
    return None if ref is None else _load(ref)


def check_gymnasium_def(defn: GymnasiumEnvDef, loc) -> None:
    """Light checks of a `kind: gymnasium` env file: no module imported, no env built."""
    if not defn.env_id:
        raise loc.error("`env_id` must name a gymnasium id or `module:Class`", "env_id")
    if not defn.predicates and not defn.atoms:
        raise loc.error(
            "`predicates` must name a Python module that registers the predicates, or "
            "`atoms` declare them",
            "predicates",
        )
    from dirl_cli.envs.wrappers import YamlProblem, check_yaml, declared_names
    from dirl_cli.predicates.declarative import AtomProblem, check_atoms
    from dirl_cli.predicates.derived import DerivedProblem, compile_derived, located_error

    try:
        check_yaml(defn)
        names = declared_names(defn.observation)
        derived = compile_derived(defn.derived, names) if names or not defn.predicates else {}
        if defn.atoms is not None and (derived or not defn.derived):
            check_atoms(defn.atoms, names, derived=derived)
        if defn.walls is not None:
            from dirl_cli.envs.gym_walls import WallsProblem, check_walls_yaml

            try:
                check_walls_yaml(defn.walls, names)
            except WallsProblem as e:
                raise loc.error(e.message, *e.keys) from None
    except DerivedProblem as e:
        raise located_error(loc, e.message, e.keys, e.column) from None
    except (YamlProblem, AtomProblem) as e:
        raise loc.error(e.message, *e.keys) from None


def check_env(env: EnvDef, loc) -> None:
    """What only building the environment shows (``dirl check``; a gymnasium env file's
    module, REGISTRY, env id and spaces), located at the offending key of ``loc``."""
    ref = env_kind(env).check_built
    if ref is not None:
        _load(ref)(env, loc)


__all__ = [
    "ENV_KINDS",
    "EnvKind",
    "FetchEnvDef",
    "RoomsEnvDef",
    "check_env",
    "check_env_file",
    "check_gymnasium_def",
    "env_kind",
    "make_sim",
    "predicate_registry",
    "require_extra",
    "run_plotter",
]
