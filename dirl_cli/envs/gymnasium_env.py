"""Any gymnasium environment as a :class:`~dirl_cli.envs.base.VecSim` (``kind: gymnasium``).

An env file::

    kind: gymnasium
    env_id: examples.pointmass:PointMassEnv   # `module:Class`, or a registered id (Pendulum-v1)
    kwargs: {size: 5.0}                         # passed to the class / gymnasium.make
    predicates: examples.pointmass.predicates   # a module with the atomic predicates

``module:Class`` may also name a function returning an env, or ``module:EnvId`` an id the
module registers on import (gymnasium's own convention). Modules are imported from
``sys.path`` plus the current directory, like ``python -m``.

**The predicates module** defines ``REGISTRY``, a
:class:`~dirl_cli.predicates.PredicateRegistry` whose atoms bind to vectorised functions of
the observation (positive exactly when the predicate holds). Optionally also:

* ``OBSERVATION``: names of the observation's coordinates (``dirl export`` records them);
* ``get_state(env) -> np.ndarray`` and ``set_state(env, state) -> observation`` (``env`` is
  the unwrapped env), for envs you cannot change.

**Saving and restoring states** (the paper's Assumption 1), as the env file's ``state:``
says (default ``auto``): the module's ``get_state`` / ``set_state`` when it has them, else
the unwrapped env's own ``get_state()`` / ``set_state(state)`` methods (``set_state``
returns the observation of the env the class, function or id builds), else the whole
MuJoCo physics plus the env's numeric attributes (:mod:`dirl_cli.envs.mujoco_state`); such
a state row ends with the observation. An env with none of these, or one whose unwrapped
env has ``can_restore = False``, runs in *replay* mode: dirl then reaches a vertex's
region by re-running the best path policy from a fresh start
(:mod:`dirl_cli.planning.replay`, the paper's Limitations section). Its states are rows
``[seed, steps, *observation]``: the reset seed the copy started from, the steps it took
since, and where it is now; ``reset`` accepts only fresh rows (``steps == 0``), and
:meth:`GymnasiumSim.origins` turns any row back into the fresh row it started from.

The env file may also pick and name the observation's parts, name gymnasium wrappers and
declare atoms (:mod:`dirl_cli.envs.wrappers`, :mod:`dirl_cli.predicates.declarative`).
Observations are ``Box`` parts; actions a ``Box`` with finite bounds or ``Discrete`` (the
policy scores each action, the argmax is taken). Episodes have no time limit here
(dirl's horizons apply): a registered env's ``TimeLimit`` is left out, one inside a built
env is switched off (an env file's ``TimeLimit`` is counted per episode by dirl), and a
copy whose env reports ``terminated`` (or ``truncated``) is frozen at its last observation
until the next reset.
"""

from __future__ import annotations

import dataclasses
import importlib
import os
import sys
import traceback
import warnings
from collections.abc import Callable
from types import ModuleType
from typing import Any

import numpy as np

from dirl_cli.core.errors import ConfigError, DirlError, did_you_mean
from dirl_cli.envs import wrappers as yw
from dirl_cli.envs.defs import GymnasiumEnvDef
from dirl_cli.envs.wrappers import Selector, YamlProblem
from dirl_cli.predicates import PredicateRegistry
from dirl_cli.predicates.declarative import AtomProblem, registry_from_atoms
from dirl_cli.predicates.derived import DerivedProblem, compile_derived, located_error

_SEED_HIGH = 2**31 - 1


class _Problem(Exception):
    """A problem with one key of a gymnasium env file (located by the caller when it can);
    ``detail`` is the user's own traceback when their code raised."""

    def __init__(self, key: str | tuple, message: str, detail: str = ""):
        super().__init__(message)
        self.keys = key if isinstance(key, tuple) else (key,)
        self.key = ".".join(str(k) for k in self.keys)
        self.message = message
        self.detail = detail

    @classmethod
    def of(cls, e: YamlProblem | AtomProblem) -> _Problem:
        return cls(tuple(e.keys) or ("env_id",), e.message)


def _located(defn: GymnasiumEnvDef, problem: _Problem, loc: Any = None) -> DirlError:
    if loc is not None:
        err = loc.error(problem.message, *problem.keys)
    else:
        err = ConfigError(f"environment `{defn.name}`: `{problem.key}`: {problem.message}")
    if problem.detail:  # the one-line message first, then the user's traceback under it
        err.message = f"{err.message}\n{problem.detail}"
    return err


def located_factory(defn: GymnasiumEnvDef) -> Callable[[], Any]:
    """:func:`env_factory`, a problem with the env file raised as a located error."""
    try:
        return env_factory(defn)
    except _Problem as p:
        raise _located(defn, p) from None


def user_traceback(e: BaseException) -> str:
    """The traceback of ``e`` from the user's own code on: the frames of dirl and of the
    import machinery before it are left out."""
    machinery = os.path.dirname(importlib.__file__)
    tb = e.__traceback__
    while tb is not None and (
        (name := tb.tb_frame.f_code.co_filename) == __file__
        or name.startswith("<frozen importlib")
        or os.path.dirname(name) == machinery
    ):
        tb = tb.tb_next
    lines = traceback.format_exception(type(e), e, tb)
    if tb is None and lines and lines[0].startswith("Traceback"):
        lines = lines[1:]
    text = "".join(lines).rstrip("\n")
    return "\n".join("    " + line for line in text.splitlines())


def import_user_module(name: str, key: str) -> ModuleType:
    """Import ``name`` as ``python -m`` would (the current directory is searched too)."""
    if not name or not all(part.isidentifier() for part in name.split(".")):
        raise _Problem(key, f"`{name}` is not a Python module path (like `package.module`)")
    cwd = os.getcwd()
    if cwd not in sys.path and "" not in sys.path:
        sys.path.append(cwd)
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as e:
        missing = e.name or name
        if name == missing or name.startswith(missing + "."):
            raise _Problem(
                key,
                f"cannot import module `{name}`: no module named `{missing}` (looked in "
                "sys.path and the current directory)",
            ) from None
        raise _Problem(key, f"importing module `{name}` failed: {e}", user_traceback(e)) from e
    except Exception as e:  # the user's module raised on import
        raise _Problem(
            key, f"importing module `{name}` failed: {type(e).__name__}: {e}", user_traceback(e)
        ) from e


def load_predicates_module(defn: GymnasiumEnvDef) -> ModuleType | None:
    """The env's predicates module, checked for a ``REGISTRY`` (None: the env file declares
    its predicates under ``atoms:`` and names no module)."""
    if not defn.predicates:
        if defn.atoms:
            return None
        raise _Problem(
            "predicates",
            "name a Python module that defines REGISTRY (the atomic predicates), or declare "
            "them under `atoms:`",
        )
    mod = import_user_module(defn.predicates, "predicates")
    reg = getattr(mod, "REGISTRY", None)
    if not isinstance(reg, PredicateRegistry):
        got = "nothing" if reg is None else type(reg).__name__
        raise _Problem(
            "predicates",
            f"module `{defn.predicates}` must define REGISTRY, a "
            f"dirl_cli.predicates.PredicateRegistry (found {got})",
        )
    for fname in ("get_state", "set_state"):
        if hasattr(mod, fname) != hasattr(
            mod, "set_state" if fname == "get_state" else "get_state"
        ):
            raise _Problem(
                "predicates",
                f"module `{defn.predicates}` defines only one of get_state and "
                "set_state; define both (or neither)",
            )
    return mod


def env_factory(defn: GymnasiumEnvDef) -> Callable[[], Any]:
    """A function that builds one copy of the env (no time limit, no env checker)."""
    import gymnasium as gym

    env_id = defn.env_id
    if not isinstance(env_id, str) or not env_id:
        raise _Problem("env_id", "name a registered gymnasium id or `module:Class`")
    kwargs = dict(defn.kwargs or {})
    if ":" in env_id:
        mod_name, _, attr = env_id.partition(":")
        if mod_name in yw.PLUGINS and "-v" in attr:  # an installed package registering ids
            from importlib.util import find_spec

            if find_spec(mod_name) is None:
                extra = ' (pip install "dirl[fetch]")' if mod_name == "gymnasium_robotics" else ""
                raise _Problem("env_id", f"`{mod_name}` is not installed{extra}")
            mod = yw.import_plugin(mod_name)
        else:
            mod = import_user_module(mod_name, "env_id")
        target = getattr(mod, attr, None)
        if target is not None:
            if not callable(target):
                raise _Problem("env_id", f"`{env_id}` is not a class or function")
            return lambda: target(**kwargs)
        if attr not in gym.envs.registry:
            names = [
                n for n in dir(mod) if not n.startswith("_") and isinstance(getattr(mod, n), type)
            ]
            raise _Problem(
                "env_id",
                f"module `{mod_name}` has no `{attr}` and registers no such gymnasium "
                f"id{did_you_mean(attr, names + list(gym.envs.registry))}",
            )
        env_id = attr
    if env_id not in gym.envs.registry:
        hint = yw.registered_hint(env_id) or did_you_mean(env_id, list(gym.envs.registry))
        raise _Problem("env_id", f"`{env_id}` is not a registered gymnasium id{hint}")
    spec = dataclasses.replace(gym.spec(env_id), max_episode_steps=None)
    return lambda: _in_private_tmp(lambda: gym.make(spec, disable_env_checker=True, **kwargs))


POOL_MEMORY = 1024**3
"""Most memory the env instances of one simulator may take (``pool`` of them in restore
mode, one per copy in replay mode), measured on the second instance built."""


POOL_PROBE = 7
"""Instances built (after the first) to measure what one takes, before building more."""


def _resident_bytes() -> int:
    """This process's resident memory (Linux ``/proc/self/statm``; 0 elsewhere)."""
    try:
        with open("/proc/self/statm", "rb") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


def _in_private_tmp(make: Callable[[], Any]) -> Any:
    """``make()`` with Python's temporary folder a private one, removed after: an env that
    writes its model file there (gymnasium-robotics' mazes write ``ant_maze<time>.xml`` into
    ``$TMPDIR`` and never remove it; MuJoCo has read it by the time the env exists) leaves
    nothing behind."""
    import shutil
    import tempfile

    old = tempfile.tempdir
    private = tempfile.mkdtemp(prefix="dirl-make-")
    tempfile.tempdir = private
    try:
        return make()
    finally:
        tempfile.tempdir = old
        shutil.rmtree(private, ignore_errors=True)


def time_limit(defn: GymnasiumEnvDef) -> int | None:
    """``max_episode_steps`` of a ``TimeLimit`` the env file names (dirl counts the steps of
    each of its episodes itself, so that restoring a state restarts the count)."""
    limit = None
    for name, kwargs in yw.parse_wrappers(defn.wrappers):
        if name == "TimeLimit":
            steps = kwargs.get("max_episode_steps")
            if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
                raise YamlProblem(
                    "`TimeLimit` needs `max_episode_steps`, a positive integer", "wrappers"
                )
            limit = steps if limit is None else min(limit, steps)
    return limit


def wrapped_factory(defn: GymnasiumEnvDef) -> Callable[[], Any]:
    """:func:`env_factory` with the env file's wrappers around each copy (``TimeLimit``
    left to dirl: :func:`time_limit`)."""
    make = env_factory(defn)
    time_limit(defn)
    others = dataclasses.replace(
        defn,
        wrappers=[
            w
            for w in (defn.wrappers or ())
            if (w if isinstance(w, str) else w.get("name")) != "TimeLimit"
        ],
    )

    def build():
        return yw.apply_wrappers(_without_time_limit(make()), others)

    return build


def _without_time_limit(env: Any) -> Any:
    """``env`` with every ``TimeLimit`` in its wrapper chain switched off: its counter is
    the instance's, not an episode's, once instances are shared and states restored (the
    env file's own ``TimeLimit`` is counted per episode by dirl)."""
    import gymnasium as gym

    e = env
    while isinstance(e, gym.Wrapper):
        if isinstance(e, gym.wrappers.TimeLimit):
            e._max_episode_steps = sys.maxsize
        e = e.env
    return env


def _spaces(env: Any, env_id: str, defn: GymnasiumEnvDef | None = None):
    from gymnasium import spaces

    obs_space, act_space = env.observation_space, env.action_space
    try:
        selector = Selector(obs_space, defn.observation if defn is not None else None)
    except YamlProblem as e:
        raise _Problem.of(e) from None
    if isinstance(act_space, spaces.Discrete):  # a score per action in [-1, 1]; argmax acts
        n = int(act_space.n)
        if n < 2:
            raise _Problem("env_id", f"`{env_id}` has {n} action; nothing to choose")
        return selector, n, -np.ones(n), np.ones(n), ("discrete", int(act_space.start))
    if not isinstance(act_space, spaces.Box) or len(act_space.shape) != 1:
        raise _Problem(
            "env_id",
            f"`{env_id}` has action space {act_space}; dirl's learners need a flat "
            "Box of continuous actions or a Discrete one",
        )
    low = np.asarray(act_space.low, dtype=np.float64)
    high = np.asarray(act_space.high, dtype=np.float64)
    if not (np.isfinite(low).all() and np.isfinite(high).all()):
        raise _Problem(
            "env_id",
            f"`{env_id}` has unbounded actions {act_space}; dirl's policies need finite "
            "bounds (wrap the env, e.g. with gymnasium.wrappers.ClipAction)",
        )
    return selector, int(act_space.shape[0]), low, high, act_space.dtype


class _States:
    """How one env's states are saved: ``mode`` is ``module`` (the predicates module's
    get_state/set_state), ``methods`` (the unwrapped env's), ``mujoco`` (its physics,
    :mod:`dirl_cli.envs.mujoco_state`) or ``replay`` (none)."""

    def __init__(self, mode: str, get=None, set_=None, mujoco=None):
        self.mode, self.get, self.set, self.mujoco = mode, get, set_, mujoco


def states_of(module: ModuleType | None, env: Any, defn: GymnasiumEnvDef | None = None) -> _States:
    """The way ``env``'s states are saved, following the env file's ``state:``."""
    want = defn.state if defn is not None else "auto"
    raw = env.unwrapped
    if want == "replay" or getattr(raw, "can_restore", True) is False:
        return _States("replay")
    if want in ("auto", "methods"):
        if module is not None and hasattr(module, "get_state"):
            return _States(
                "module",
                lambda e: module.get_state(e.unwrapped),
                lambda e, s: module.set_state(e.unwrapped, s),
            )
        if callable(getattr(raw, "get_state", None)) and callable(getattr(raw, "set_state", None)):
            return _States(
                "methods", lambda e: e.unwrapped.get_state(), lambda e, s: e.unwrapped.set_state(s)
            )
        if want == "methods":
            raise _Problem(
                "state",
                f"`state: methods`, but `{type(raw).__name__}` has no get_state()/set_state() "
                "(and the predicates module defines none)",
            )
    from dirl_cli.envs.mujoco_state import MujocoState, find_physics

    opts = dict(defn.reset_options) if defn and defn.reset_options else None
    if want == "attributes":
        if not defn.state_attributes:
            raise _Problem(
                "state",
                "`state: attributes` saves the unwrapped env's attributes listed in "
                "`state_attributes` (e.g. `[state]`); list them",
            )
        try:
            env.reset(seed=0, options=opts)
            return _States(
                "attributes", mujoco=MujocoState(env, defn.state_attributes, physics=False)
            )
        except ValueError as e:
            raise _Problem("state_attributes", str(e)) from None
    found = find_physics(raw)
    if isinstance(found, str):
        if want == "mujoco":
            raise _Problem(
                "state", f"`state: mujoco`, but {found}; use `state: auto` (replay mode)"
            )
        return _States("replay")
    attrs = defn.state_attributes if defn is not None else None
    try:
        env.reset(seed=0, options=opts)
        return _States("mujoco", mujoco=MujocoState(env, attrs))  # attributes set by reset too
    except ValueError as e:
        raise _Problem("state_attributes", str(e)) from None


def _key(defn: GymnasiumEnvDef) -> str:
    return repr(dataclasses.replace(defn, name="", plot=None, pool=1))


_PASSED: dict[str, list[str]] = {}  # definitions already checked in this process -> obs names
_BOUNDS: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # -> the observation space's bounds
_ROW_OBS: dict[str, bool] = {}  # -> whether its state rows end with the observation


def check_envdef(defn: GymnasiumEnvDef, loc: Any = None) -> None:
    """Everything ``dirl check`` verifies: the module and its REGISTRY, the env id, a built env's
    spaces, the observation parts and the declared atoms. Errors are located at the offending
    key of the env file when ``loc`` is given. A definition that passed once is not built
    again in the same process."""
    if _key(defn) in _PASSED:
        return
    try:
        module = load_predicates_module(defn)
        make = wrapped_factory(defn)
        try:
            env = make()
        except (_Problem, YamlProblem):  # a wrapper of dirl's table: located, no traceback
            raise
        except Exception as e:  # the user's env raised
            raise _Problem(
                "env_id",
                f"building `{defn.env_id}` with kwargs {dict(defn.kwargs)} failed: "
                f"{type(e).__name__}: {e}",
                user_traceback(e),
            ) from e
        try:
            selector = _spaces(env, defn.env_id, defn)[0]
            mode = states_of(module, env, defn).mode
            bounds = selector_bounds(selector)  # kept: the emptiness check reads them
        finally:
            env.close()
        named = list(getattr(module, "OBSERVATION", None) or []) if module is not None else []
        use = named if defn.observation is None and len(named) == selector.dim else selector.names
        use = [str(n) for n in use]
        if defn.atoms:
            registry_from_atoms(
                defn.atoms, use, selector.dim, derived=derived_coordinates(defn, use)
            )
        if defn.walls is not None:
            from dirl_cli.envs.gym_walls import WallsProblem, wall_grid

            try:
                wall_grid(defn, use, selector.dim)
            except WallsProblem as e:
                raise _Problem(tuple(e.keys), e.message) from None
    except DerivedProblem as e:
        if loc is not None:
            raise located_error(loc, e.message, e.keys, e.column) from None
        raise _located(defn, _Problem(tuple(e.keys), e.message)) from None
    except (YamlProblem, AtomProblem) as e:
        raise _located(defn, _Problem.of(e), loc) from None
    except _Problem as p:
        raise _located(defn, p, loc) from p.__cause__
    _PASSED[_key(defn)] = use
    _BOUNDS[_key(defn)] = bounds
    _ROW_OBS[_key(defn)] = mode in ("mujoco", "attributes", "replay")


def observation_names(defn: GymnasiumEnvDef) -> list[str]:
    """The names of the coordinates dirl sees (the env is checked once per process)."""
    check_envdef(defn)
    return list(_PASSED[_key(defn)])


def predicate_registry(defn: GymnasiumEnvDef) -> PredicateRegistry:
    """The env's atomic predicates: the predicates module's REGISTRY, plus the atoms the env
    file declares (the env itself is checked once per process)."""
    names = observation_names(defn)
    module = load_predicates_module(defn)
    if not defn.atoms:
        return module.REGISTRY
    reg = PredicateRegistry(module.REGISTRY.kind if module is not None else "gymnasium")
    if module is not None:
        for decl in module.REGISTRY.decls():
            reg.add(decl)
    return registry_from_atoms(
        defn.atoms, names, len(names), reg, derived=derived_coordinates(defn, names)
    )


def derived_coordinates(defn: GymnasiumEnvDef, names: list[str]) -> dict[str, Any]:
    """The env file's ``derived:`` coordinates as expressions over the observation (named
    ``names``): :mod:`dirl_cli.predicates.derived`."""
    return compile_derived(defn.derived, names)


class GymnasiumSim:
    """``n`` copies of a gymnasium env stepped in lockstep (implements VecSim).

    When states can be restored, at most ``envdef.pool`` env instances are built, however
    many copies a batch has: a copy lives in a state row while it is not on an instance,
    and is put back on one (``set``) when it steps. In replay mode every copy needs its own
    instance (a state cannot be moved); instances are kept across resets either way.

    Args:
        envdef: The env file's definition.
        n: Copies to pre-allocate (the batch follows the last :meth:`reset`).
        restore: False forces replay mode even when the env can restore states; True
            raises when it cannot; None (default) restores when possible.
    """

    def __init__(self, envdef: GymnasiumEnvDef, n: int = 1, restore: bool | None = None):
        try:
            self.module = load_predicates_module(envdef)
            self._make = wrapped_factory(envdef)
            self._limit = time_limit(envdef)
            template = self._make()
            self.built = 1
            self._select, self.act_dim, self.act_low, self.act_high, self._act_dtype = _spaces(
                template, envdef.env_id, envdef
            )
            states = states_of(self.module, template, envdef)
        except (YamlProblem, AtomProblem) as e:
            raise _located(envdef, _Problem.of(e)) from None
        except _Problem as p:
            raise _located(envdef, p) from p.__cause__
        self.envdef = envdef
        self.discrete = isinstance(self._act_dtype, tuple)
        """Discrete actions: the policy's ``act_dim`` outputs score the actions (argmax)."""
        self.obs_dim = self._select.dim
        named = list(getattr(self.module, "OBSERVATION", None) or []) if self.module else []
        self.obs_names = named or (self._select.names if envdef.observation is not None else None)
        if restore is True and states.mode == "replay":
            raise ConfigError(
                f"environment `{envdef.name}`: `{envdef.env_id}` cannot save and restore "
                "states (no get_state/set_state, no MuJoCo physics)"
            )
        self.can_restore = states.mode != "replay" and restore is not False
        if not self.can_restore:
            states = _States("replay")
        self.state_mode = states.mode
        self._states = states
        ours = [w for w, _ in yw.parse_wrappers(envdef.wrappers) if w != "TimeLimit"]
        self._wrapped_obs = _observation_chain(template, len(ours))
        template.reset(seed=0, options=self._options())
        self._envs = [template]
        self._pool = int(envdef.pool) if self.can_restore else None
        if states.mujoco is not None:
            self.state_dim = states.mujoco.size + self.obs_dim  # [physics, extras, observation]
        elif self.can_restore:
            self.state_dim = int(np.asarray(states.get(template), dtype=np.float64).size)
        else:
            self.state_dim = 2 + self.obs_dim  # [seed, steps, *observation]
        self._obs = np.zeros((0, self.obs_dim))
        self._seed = np.zeros(0)
        self._steps = np.zeros(0)
        self._ended = np.zeros(0, dtype=bool)
        self._rows = np.zeros((0, self.state_dim))  # restore mode: copies off an instance
        self._on: list[int] = [-1]  # instance -> the copy it holds (-1: none)
        self._where = np.zeros(0, dtype=np.int64)  # copy -> its instance (-1: in _rows)
        self._resize(n)

    @property
    def n(self) -> int:
        return len(self._obs)

    @property
    def preferred_batch(self) -> int | None:
        """Rollouts per batch that step without moving copies between instances."""
        return self._pool

    @property
    def obs_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(low, high)`` of each coordinate dirl sees, from the observation space
        (:class:`~dirl_cli.envs.base.ObservationBounds`)."""
        return selector_bounds(self._select)

    @property
    def ended(self) -> np.ndarray:
        """Bool (n,): the copies their env has ended (terminated or truncated) since the
        last reset; they stay frozen until the next one."""
        return self._ended.copy()

    @property
    def start_mode(self) -> str:
        return "restore" if self.can_restore else "replay"

    def _options(self) -> dict[str, Any] | None:
        return dict(self.envdef.reset_options) if self.envdef.reset_options else None

    def _build(self) -> Any:
        # An instance that ended an episode and then had a state put back on it through its
        # attributes still holds its env's own end-of-episode bookkeeping (CartPole's
        # steps_beyond_terminated), so the env warns that it is stepped after terminating;
        # dirl never steps a copy that ended, so that warning is always about a restored one.
        warnings.filterwarnings(
            "ignore", message=r".*calling 'step\(\)' even though this environment"
        )
        env = self._make()
        self.built += 1
        env.reset(seed=len(self._envs), options=self._options())
        self._envs.append(env)
        self._on.append(-1)
        return env

    def _resize(self, n: int) -> None:
        want = n if self._pool is None else min(n, self._pool)
        if len(self._envs) == 1 and want > POOL_PROBE + 1:  # measure POOL_PROBE instances
            before = _resident_bytes()
            for _ in range(POOL_PROBE):
                self._build()
            one = (_resident_bytes() - before) / POOL_PROBE
            if one > 0 and one * want > POOL_MEMORY:
                from dirl_cli.core.limits import gib

                field = "pool" if self._pool is not None else "the batch (replay mode)"
                raise DirlError(
                    f"{self.envdef.name or self.envdef.env_id}: {want} instances of "
                    f"`{self.envdef.env_id}` at ~{one / 2**20:.0f} MiB each would take "
                    f"{gib(one * want)}, more than {gib(POOL_MEMORY)}; lower {field}"
                )
        while len(self._envs) < max(want, 1):
            self._build()
        if n != self.n:
            self._obs = np.zeros((n, self.obs_dim))
            self._seed = np.zeros(n)
            self._steps = np.zeros(n)
            self._ended = np.zeros(n, dtype=bool)
            self._rows = np.zeros((n, self.state_dim))
            self._where = np.full(n, -1, dtype=np.int64)
            self._on = [-1] * len(self._envs)

    def _observation(self, obs: Any) -> np.ndarray:
        o = self._select(obs)
        if o.shape != (self.obs_dim,):
            raise ValueError(
                f"{self.envdef.env_id}: observation of shape {o.shape}, expected ({self.obs_dim},)"
            )
        return o

    # -- restore mode: copies on and off instances -----------------------------------------

    def _save(self, env: Any) -> np.ndarray:
        if self._states.mujoco is not None:
            return self._states.mujoco.get(env)
        return np.asarray(self._states.get(env), dtype=np.float64).reshape(-1)

    def _put(self, env: Any, row: np.ndarray) -> np.ndarray:
        """Restore ``row`` on ``env``; the observation dirl sees."""
        if self._states.mujoco is not None:
            self._states.mujoco.set(env, row[: self._states.mujoco.size])
            return row[self._states.mujoco.size :].copy()
        obs = self._states.set(env, row)
        if obs is None:
            raise TypeError(f"{self.envdef.env_id}: set_state must return the observation")
        return self._observation(self._wrapped_obs(obs))

    def _row(self, i: int) -> np.ndarray:
        """Copy ``i``'s state row (read from its instance when it is on one)."""
        p = int(self._where[i])
        if p < 0:
            return self._rows[i]
        row = self._save(self._envs[p])
        if self._states.mujoco is not None:
            row = np.concatenate([row, self._obs[i]])
        return row

    def _evict(self, p: int) -> None:
        held = self._on[p]
        if held >= 0:
            self._rows[held] = self._row(held)
            self._where[held] = -1
            self._on[p] = -1

    def _hold(self, i: int) -> Any:
        """The instance copy ``i`` is on, putting it on one if it is not."""
        p = int(self._where[i])
        if p >= 0:
            return self._envs[p]
        p = i % len(self._envs)
        self._evict(p)
        self._put(self._envs[p], self._rows[i])  # the observation is already in _obs[i]
        self._on[p], self._where[i] = i, p
        return self._envs[p]

    # -- VecSim --------------------------------------------------------------------------

    def initial_states(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` states of the env's own ``reset(seed=...)``, the seeds drawn from ``rng``."""
        if not self._envs:
            self._build()
        if self.can_restore:
            self._evict(0)
        env = self._envs[0]
        out = np.empty((n, self.state_dim))
        for i, seed in enumerate(rng.integers(0, _SEED_HIGH, size=n)):
            obs, _ = env.reset(seed=int(seed), options=self._options())
            if self._states.mujoco is not None:
                out[i] = np.concatenate([self._save(env), self._observation(obs)])
            elif self.can_restore:
                out[i] = self._save(env)
            else:
                out[i, 0], out[i, 1] = seed, 0.0
                out[i, 2:] = self._observation(obs)
        return out

    def reset(self, states: np.ndarray) -> np.ndarray:
        states = np.asarray(states, dtype=np.float64)
        if states.ndim != 2 or states.shape[1] != self.state_dim:
            raise ValueError(f"states must have shape (n, {self.state_dim}), got {states.shape}")
        if not self.can_restore and np.any(states[:, 1] != 0):
            raise ValueError(
                f"{self.envdef.env_id} runs in replay mode (it does not restore states): reset "
                "takes fresh start rows only, with steps == 0 (see origins())"
            )
        n = len(states)
        self._resize(n)
        if self.can_restore:
            self._on = [-1] * len(self._envs)
            self._where[:] = -1
            self._rows[:] = states
            if self._states.mujoco is not None:  # the row holds the observation: put it on lazily
                self._obs[:] = states[:, self._states.mujoco.size :]
            else:  # set_state gives the observation
                for i in range(n):
                    p = i % len(self._envs)
                    self._evict(p)
                    self._obs[i] = self._put(self._envs[p], states[i])
                    self._on[p], self._where[i] = i, p
        else:
            for i, (env, row) in enumerate(zip(self._envs, states, strict=False)):
                obs, _ = env.reset(seed=int(row[0]), options=self._options())
                self._seed[i] = row[0]
                self._obs[i] = self._observation(obs)
        self._steps[:] = 0
        self._ended[:] = False
        return self._obs.copy()

    def step(self, actions: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        a = np.clip(np.asarray(actions, dtype=np.float64), self.act_low, self.act_high)
        if a.shape != (self.n, self.act_dim):
            raise ValueError(f"actions must have shape ({self.n}, {self.act_dim}), got {a.shape}")
        go = ~self._ended if active is None else (np.asarray(active, dtype=bool) & ~self._ended)
        if self.discrete:  # the policy scores each action; the best one is taken
            a = np.argmax(a, axis=1) + self._act_dtype[1]
        else:
            a = a.astype(self._act_dtype, copy=False)
        for i in np.flatnonzero(go):
            env = self._hold(i) if self.can_restore else self._envs[i]
            obs, _, terminated, truncated, _ = env.step(a[i])
            self._obs[i] = self._observation(obs)
            self._steps[i] += 1
            if (
                terminated
                or truncated
                or (self._limit is not None and self._steps[i] >= self._limit)
            ):
                self._ended[i] = True
        return self._obs.copy()

    def get_states(self) -> np.ndarray:
        if self.can_restore:
            return np.stack([self._row(i) for i in range(self.n)])
        return np.concatenate([self._seed[:, None], self._steps[:, None], self._obs], axis=1)

    def origins(self, states: np.ndarray) -> np.ndarray:
        """Replay mode: the fresh start row each state row began from (restorable by reset)."""
        if self.can_restore:
            raise RuntimeError("origins() is for envs in replay mode; this one restores states")
        rows = np.array(states, dtype=np.float64)
        rows[:, 1] = 0.0
        return rows

    def close(self) -> None:
        for env in self._envs:
            env.close()
        self._envs = []
        self._on = []
        self._obs = np.zeros((0, self.obs_dim))


def _observation_chain(env: Any, layers: int) -> Callable[[Any], Any]:
    """``set_state``'s observation (that of the env the class, function or id builds) as
    the env file's wrappers (the outer ``layers`` of ``env``) pass it on."""
    import gymnasium as gym

    chain = []
    e = env
    for _ in range(layers):
        if not isinstance(e, gym.Wrapper):
            break
        if isinstance(e, gym.ObservationWrapper):
            chain.append(e)
        e = e.env
    chain.reverse()

    def through(obs: Any) -> Any:
        for w in chain:
            obs = w.observation(obs)
        return obs

    return through


def observation_bounds(defn: GymnasiumEnvDef) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` of each coordinate dirl sees, from the observation space (infinite
    where the space is unbounded); read when the env is checked, once per process."""
    check_envdef(defn)
    return _BOUNDS[_key(defn)]


def selector_bounds(selector: Selector) -> tuple[np.ndarray, np.ndarray]:
    """The bounds of the coordinates ``selector`` picks from its space's Box parts."""
    from gymnasium import spaces

    space = selector.space

    def flat(box: Any) -> tuple[np.ndarray, np.ndarray]:
        return (
            np.asarray(box.low, dtype=np.float64).reshape(-1),
            np.asarray(box.high, dtype=np.float64).reshape(-1),
        )

    parts = getattr(selector, "_parts", [])
    if not parts:
        box = spaces.flatten_space(space) if isinstance(space, spaces.Dict) else space
        return flat(box)
    lows, highs = [], []
    for key, idx in parts:
        lo, hi = flat(space.spaces[key] if key is not None else space)
        lows.append(lo[idx])
        highs.append(hi[idx])
    return np.concatenate(lows), np.concatenate(highs)


def walls_of(defn: GymnasiumEnvDef) -> Any:
    """The env file's walls as a :class:`~dirl_cli.envs.gym_walls.WallGrid` (None without
    ``walls:``), located errors for a wrong one."""
    if defn.walls is None:
        return None
    from dirl_cli.envs.gym_walls import WallsProblem, wall_grid

    names = observation_names(defn)
    try:
        return wall_grid(defn, names, len(names), observation_bounds(defn))
    except WallsProblem as e:
        raise _located(defn, _Problem(tuple(e.keys), e.message)) from None


def rows_end_with_observation(defn: GymnasiumEnvDef) -> bool:
    """Whether the world's state rows end with the observation dirl sees (MuJoCo and
    attribute states, replay rows); a module's or the env's own get_state rows need not.
    Read when the env is checked, once per process."""
    check_envdef(defn)
    return _ROW_OBS[_key(defn)]
