"""Environment kinds: where each kind's predicates and simulator live (imported lazily)."""

from __future__ import annotations

from importlib import import_module
from importlib.util import find_spec
from typing import Any

from dirl_cli.envdefs import EnvDef, FetchEnvDef, GymnasiumEnvDef, RoomsEnvDef
from dirl_cli.errors import DirlError
from dirl_cli.predicates import PredicateRegistry

_PREDICATES = {
    "rooms": "dirl_cli.predicates.rooms:REGISTRY",
    "fetch": "dirl_cli.predicates.fetch:REGISTRY",
}
_SIMS = {
    "rooms": "dirl_cli.envs.rooms:RoomsSim",
    "fetch": "dirl_cli.envs.fetch:FetchSim",
}


# env kind -> (the pip extra that brings its simulator, the modules it needs)
_EXTRAS = {"fetch": ("fetch", ("mujoco", "gymnasium_robotics"), "the Fetch arm needs MuJoCo")}


def require_extra(kind: str) -> None:
    """A one-line error naming the pip extra when an env kind's simulator is not installed."""
    if kind not in _EXTRAS:
        return
    extra, modules, why = _EXTRAS[kind]
    missing = [m for m in modules if find_spec(m) is None]
    if missing:
        names = " and ".join(m.replace("_", "-") for m in missing)
        raise DirlError(
            f"{why}: {names} not installed; install the extra with: pip install \"dirl[{extra}]\""
        )


def _load(ref: str) -> Any:
    module, _, attr = ref.partition(":")
    return getattr(import_module(module), attr)


def predicate_registry(env: EnvDef) -> PredicateRegistry:
    """The atomic predicates an environment understands."""
    if isinstance(env, GymnasiumEnvDef):
        from dirl_cli.envs.gymnasium_env import predicate_registry as gym_registry

        return gym_registry(env)
    return _load(_PREDICATES[env.kind])


def make_sim(env: EnvDef, **kwargs: Any):
    """A :class:`~dirl_cli.envs.base.VecSim` for the environment."""
    if isinstance(env, GymnasiumEnvDef):
        from dirl_cli.envs.gymnasium_env import GymnasiumSim

        return GymnasiumSim(env, **kwargs)
    require_extra(env.kind)
    return _load(_SIMS[env.kind])(env, **kwargs)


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

    try:
        check_yaml(defn)
        if defn.atoms is not None:
            check_atoms(defn.atoms, declared_names(defn.observation))
    except (YamlProblem, AtomProblem) as e:
        raise loc.error(e.message, *e.keys) from None


def check_env(env: EnvDef, loc) -> None:
    """What only building the environment shows (``dirl check``; a gymnasium env file's
    module, REGISTRY, env id and spaces), located at the offending key of ``loc``."""
    if isinstance(env, GymnasiumEnvDef):
        from dirl_cli.envs.gymnasium_env import check_envdef

        check_envdef(env, loc)


__all__ = [
    "FetchEnvDef",
    "RoomsEnvDef",
    "check_env",
    "check_gymnasium_def",
    "make_sim",
    "predicate_registry",
    "require_extra",
]
