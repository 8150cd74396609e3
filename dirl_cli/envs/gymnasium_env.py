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

**Saving and restoring states** (the paper's Assumption 1): the module's ``get_state`` /
``set_state`` when it has them, else the unwrapped env's own ``get_state()`` /
``set_state(state)`` methods (``set_state`` returns the observation). An env without them,
or one whose unwrapped env has ``can_restore = False``, runs in *replay* mode: dirl then
reaches a vertex's region by re-running the best path policy from a fresh start
(:mod:`dirl_cli.planning.replay`, the paper's Limitations section). Its states are rows
``[seed, steps, *observation]``: the reset seed the copy started from, the steps it took
since, and where it is now; ``reset`` accepts only fresh rows (``steps == 0``), and
:meth:`GymnasiumSim.origins` turns any row back into the fresh row it started from.

Observations must be a flat ``Box``; actions a ``Box`` with finite bounds. Episodes have no
time limit here (dirl's horizons apply): a registered env's ``TimeLimit`` is left out, and a
copy whose env reports ``terminated`` (or ``truncated``) is frozen at its last observation
until the next reset.
"""

from __future__ import annotations

import dataclasses
import importlib
import os
import sys
import traceback
from collections.abc import Callable
from types import ModuleType
from typing import Any

import numpy as np

from dirl_cli.envdefs import GymnasiumEnvDef
from dirl_cli.errors import ConfigError, DirlError, did_you_mean
from dirl_cli.predicates import PredicateRegistry

_SEED_HIGH = 2**31 - 1


class _Problem(Exception):
    """A problem with one key of a gymnasium env file (located by the caller when it can);
    ``detail`` is the user's own traceback when their code raised."""

    def __init__(self, key: str, message: str, detail: str = ""):
        super().__init__(message)
        self.key = key
        self.message = message
        self.detail = detail


def _located(defn: GymnasiumEnvDef, problem: _Problem, loc: Any = None) -> DirlError:
    if loc is not None:
        err = loc.error(problem.message, problem.key)
    else:
        err = ConfigError(f"environment `{defn.name}`: `{problem.key}`: {problem.message}")
    if problem.detail:  # the one-line message first, then the user's traceback under it
        err.message = f"{err.message}\n{problem.detail}"
    return err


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


def load_predicates_module(defn: GymnasiumEnvDef) -> ModuleType:
    """The env's predicates module, checked for a ``REGISTRY``."""
    if not defn.predicates:
        raise _Problem(
            "predicates", "name a Python module that defines REGISTRY (the atomic predicates)"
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
        raise _Problem(
            "env_id",
            f"`{env_id}` is not a registered gymnasium id"
            f"{did_you_mean(env_id, list(gym.envs.registry))}",
        )
    spec = dataclasses.replace(gym.spec(env_id), max_episode_steps=None)
    return lambda: gym.make(spec, disable_env_checker=True, **kwargs)


def _spaces(env: Any, env_id: str) -> tuple[int, int, np.ndarray, np.ndarray, Any]:
    from gymnasium import spaces

    obs_space, act_space = env.observation_space, env.action_space
    if not isinstance(obs_space, spaces.Box) or len(obs_space.shape) != 1:
        raise _Problem(
            "env_id",
            f"`{env_id}` has observation space {obs_space}; dirl needs a flat Box "
            "(wrap the env, e.g. with gymnasium.wrappers.FlattenObservation)",
        )
    if not isinstance(act_space, spaces.Box) or len(act_space.shape) != 1:
        raise _Problem(
            "env_id",
            f"`{env_id}` has action space {act_space}; dirl's learners need a flat "
            "Box of continuous actions",
        )
    low = np.asarray(act_space.low, dtype=np.float64)
    high = np.asarray(act_space.high, dtype=np.float64)
    if not (np.isfinite(low).all() and np.isfinite(high).all()):
        raise _Problem(
            "env_id",
            f"`{env_id}` has unbounded actions {act_space}; dirl's policies need finite "
            "bounds (wrap the env, e.g. with gymnasium.wrappers.ClipAction)",
        )
    return int(obs_space.shape[0]), int(act_space.shape[0]), low, high, act_space.dtype


def state_functions(module: ModuleType, env: Any):
    """``(get, set)`` acting on one env copy, or None when the env cannot restore a state."""
    raw = env.unwrapped
    if getattr(raw, "can_restore", True) is False:
        return None
    if hasattr(module, "get_state"):
        return (lambda e: module.get_state(e.unwrapped)), (
            lambda e, s: module.set_state(e.unwrapped, s)
        )
    if callable(getattr(raw, "get_state", None)) and callable(getattr(raw, "set_state", None)):
        return (lambda e: e.unwrapped.get_state()), (lambda e, s: e.unwrapped.set_state(s))
    return None


def _key(defn: GymnasiumEnvDef) -> str:
    return repr((defn.env_id, sorted((defn.kwargs or {}).items()), defn.predicates))


_PASSED: set[str] = set()  # definitions already checked in this process


def check_envdef(defn: GymnasiumEnvDef, loc: Any = None) -> None:
    """Everything ``dirl check`` verifies: the module and its REGISTRY, the env id, a built env's
    spaces. Errors are located at the offending key of the env file when ``loc`` is given.
    A definition that passed once is not built again in the same process."""
    if _key(defn) in _PASSED:
        return
    try:
        load_predicates_module(defn)
        make = env_factory(defn)
        try:
            env = make()
        except Exception as e:  # the user's env raised
            raise _Problem(
                "env_id",
                f"building `{defn.env_id}` with kwargs {dict(defn.kwargs)} failed: "
                f"{type(e).__name__}: {e}",
                user_traceback(e),
            ) from e
        try:
            _spaces(env, defn.env_id)
        finally:
            env.close()
    except _Problem as p:
        raise _located(defn, p, loc) from p.__cause__
    _PASSED.add(_key(defn))


def predicate_registry(defn: GymnasiumEnvDef) -> PredicateRegistry:
    """The REGISTRY of the env's predicates module (the env itself is checked once per process)."""
    check_envdef(defn)
    return load_predicates_module(defn).REGISTRY


class GymnasiumSim:
    """``n`` copies of a gymnasium env stepped in lockstep (implements VecSim).

    Args:
        envdef: The env file's definition.
        n: Copies to pre-allocate (the batch follows the last :meth:`reset`).
        restore: False forces replay mode even when the env can restore states; True
            raises when it cannot; None (default) restores when possible.
    """

    def __init__(self, envdef: GymnasiumEnvDef, n: int = 1, restore: bool | None = None):
        try:
            self.module = load_predicates_module(envdef)
            self._make = env_factory(envdef)
            template = self._make()
            self.obs_dim, self.act_dim, self.act_low, self.act_high, self._act_dtype = _spaces(
                template, envdef.env_id
            )
        except _Problem as p:
            raise _located(envdef, p) from p.__cause__
        self.envdef = envdef
        self.obs_names = list(getattr(self.module, "OBSERVATION", None) or []) or None
        fns = state_functions(self.module, template)
        if restore is True and fns is None:
            raise ConfigError(
                f"environment `{envdef.name}`: `{envdef.env_id}` cannot save and restore "
                "states (no get_state/set_state)"
            )
        self.can_restore = fns is not None and restore is not False
        self._get, self._set = fns if self.can_restore else (None, None)
        template.reset(seed=0)
        self._envs = [template]
        if self.can_restore:
            self.state_dim = int(np.asarray(self._get(template), dtype=np.float64).size)
        else:
            self.state_dim = 2 + self.obs_dim  # [seed, steps, *observation]
        self._obs = np.zeros((0, self.obs_dim))
        self._seed = np.zeros(0)
        self._steps = np.zeros(0)
        self._ended = np.zeros(0, dtype=bool)
        self._resize(n)

    @property
    def n(self) -> int:
        return len(self._obs)

    @property
    def start_mode(self) -> str:
        return "restore" if self.can_restore else "replay"

    def _resize(self, n: int) -> None:
        while len(self._envs) < n:
            env = self._make()
            env.reset(seed=len(self._envs))
            self._envs.append(env)
        if n != self.n:
            self._obs = np.zeros((n, self.obs_dim))
            self._seed = np.zeros(n)
            self._steps = np.zeros(n)
            self._ended = np.zeros(n, dtype=bool)

    def _observation(self, obs: Any) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float64).reshape(-1)
        if o.shape != (self.obs_dim,):
            raise ValueError(
                f"{self.envdef.env_id}: observation of shape {o.shape}, expected ({self.obs_dim},)"
            )
        return o

    # -- VecSim --------------------------------------------------------------------------

    def initial_states(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` states of the env's own ``reset(seed=...)``, the seeds drawn from ``rng``."""
        if not self._envs:
            self._envs.append(self._make())
        env = self._envs[0]
        out = np.empty((n, self.state_dim))
        for i, seed in enumerate(rng.integers(0, _SEED_HIGH, size=n)):
            obs, _ = env.reset(seed=int(seed))
            if self.can_restore:
                out[i] = np.asarray(self._get(env), dtype=np.float64).reshape(-1)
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
        for i, (env, row) in enumerate(zip(self._envs, states, strict=False)):
            if self.can_restore:
                obs = self._set(env, row)
                if obs is None:
                    raise TypeError(f"{self.envdef.env_id}: set_state must return the observation")
            else:
                obs, _ = env.reset(seed=int(row[0]))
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
        a = a.astype(self._act_dtype, copy=False)
        for i in np.flatnonzero(go):
            obs, _, terminated, truncated, _ = self._envs[i].step(a[i])
            self._obs[i] = self._observation(obs)
            self._steps[i] += 1
            if terminated or truncated:
                self._ended[i] = True
        return self._obs.copy()

    def get_states(self) -> np.ndarray:
        if self.can_restore:
            return np.stack(
                [
                    np.asarray(self._get(e), dtype=np.float64).reshape(-1)
                    for e in self._envs[: self.n]
                ]
            )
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
        self._obs = np.zeros((0, self.obs_dim))
