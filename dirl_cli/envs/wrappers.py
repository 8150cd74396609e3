"""A gymnasium world in YAML alone: wrappers by name, observation selection, id hints.

An env file may say, beside ``env_id`` and ``kwargs``::

    wrappers:                        # gymnasium.wrappers by name, innermost first
      - {name: TimeLimit, max_episode_steps: 500}
    observation:                     # what dirl sees, in order (a flat float vector)
      - {key: observation, names: [x, y, vx, vy]}    # a key of a Dict observation
      - {key: desired_goal, index: [0, 1], names: [gx, gy]}
    reset_options: {reset_cell: [3, 1]}

``index`` is a list of positions, one position, or a slice ``"a:b"`` of the key's
flattened array; ``names`` name the selected coordinates (predicates, pictures and
exports use them). Without ``observation`` a Dict observation is flattened whole
(gymnasium's order: keys sorted) and a Box one is used as it is; the coordinates are
then named ``key[i]`` / ``obs[i]``.

The checks of :func:`check_yaml` need no gymnasium (``dirl check`` without building); the
rest runs when a simulator is built. Only the wrappers of :data:`WRAPPERS` can be named:
they take plain data (numbers, names), never a callable or a path, so an env file that
names no module runs no code of its own (:func:`names_code`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from dirl_cli.core.errors import KeyProblem, did_you_mean

WRAPPERS = (
    "TimeLimit",
    "FilterObservation",
    "FlattenObservation",
    "ClipAction",
    "RescaleAction",
    "RescaleObservation",
    "DtypeObservation",
    "ReshapeObservation",
    "RepeatAction",
)
"""The gymnasium.wrappers an env file may name: each takes only data arguments and keeps no
state of its own between steps (a restored state is then the whole state; ``TimeLimit``'s
count is dirl's)."""

PLUGINS = ("gymnasium_robotics", "ale_py", "minigrid", "highway_env", "shimmy")
"""Installed packages that register gymnasium ids on import; a bare id not registered by
gymnasium is looked up among them for a ``did you mean PACKAGE:ID`` hint."""


class YamlProblem(KeyProblem):
    """A problem at ``keys`` of the env file (the caller locates it)."""


# ------------------------------------------------------------------ load-time checks


@dataclass(frozen=True)
class Part:
    """One selected part of the observation."""

    key: str | None
    index: tuple[int, ...] | slice | None
    names: tuple[str, ...] | None


def _index(value: Any, where: tuple) -> tuple[int, ...] | slice | None:
    if value is None:
        return None
    if isinstance(value, bool):
        raise YamlProblem("`index` must be a position, a list of positions or `a:b`", *where)
    if isinstance(value, int):
        return (value,)
    if isinstance(value, str):
        lo, sep, hi = value.partition(":")
        try:
            if not sep:
                raise ValueError
            return slice(int(lo) if lo.strip() else None, int(hi) if hi.strip() else None)
        except ValueError:
            raise YamlProblem(
                f"`index: {value}` is not a slice; write `a:b` (like `0:2`) or a list of positions",
                *where,
            ) from None
    if (
        isinstance(value, list)
        and value
        and all(isinstance(i, int) and not isinstance(i, bool) for i in value)
    ):
        return tuple(value)
    raise YamlProblem("`index` must be a position, a list of positions or `a:b`", *where)


def parse_observation(value: Any) -> tuple[Part, ...] | None:
    """The ``observation:`` list as parts (no gymnasium needed)."""
    if value is None:
        return None
    items = value if isinstance(value, list) else [value]
    if not items:
        raise YamlProblem("`observation` must list at least one part", "observation")
    parts = []
    for i, item in enumerate(items):
        where = ("observation", i) if isinstance(value, list) else ("observation",)
        if isinstance(item, str):
            item = {"key": item}
        if not isinstance(item, dict):
            raise YamlProblem(
                "each part of `observation` is a key name or a mapping {key, index, names}",
                *where,
            )
        for k in item:
            if k not in ("key", "index", "names"):
                raise YamlProblem(
                    f"unknown key `{k}`{did_you_mean(str(k), ['key', 'index', 'names'])}",
                    *where,
                    k,
                )
        key = item.get("key")
        if key is not None and not isinstance(key, str):
            raise YamlProblem("`key` must be the name of a key of the Dict observation", *where)
        names = item.get("names")
        if names is not None:
            if not isinstance(names, list) or not all(
                isinstance(n, str) and n.isidentifier() for n in names
            ):
                raise YamlProblem(
                    "`names` must be a list of names (letters, digits, `_`)", *where, "names"
                )
            names = tuple(names)
        parts.append(Part(key, _index(item.get("index"), (*where, "index")), names))
    seen: set[str] = set()
    for i, p in enumerate(parts):
        for n in p.names or ():
            if n in seen:
                raise YamlProblem(f"coordinate name `{n}` is given twice", "observation", i)
            seen.add(n)
    return tuple(parts)


def declared_names(value: Any) -> list[str]:
    """The coordinate names the ``observation:`` parts declare (in order)."""
    parts = parse_observation(value) or ()
    return [n for p in parts for n in (p.names or ())]


def parse_wrappers(value: Any) -> list[tuple[str, dict[str, Any]]]:
    """``wrappers:`` as (name, kwargs) pairs, each name one of :data:`WRAPPERS`."""
    if value is None or value == ():
        return []
    if not isinstance(value, list):
        raise YamlProblem(
            "`wrappers` must be a list of `{name: WRAPPER, ...arguments}`", "wrappers"
        )
    out = []
    for i, item in enumerate(value):
        if isinstance(item, str):
            item = {"name": item}
        if not isinstance(item, dict) or not isinstance(item.get("name"), str):
            raise YamlProblem(
                "each wrapper is a name or `{name: WRAPPER, ...arguments}`", "wrappers", i
            )
        name = item["name"]
        if name not in WRAPPERS:
            raise YamlProblem(
                f"`{name}` is not a wrapper an env file can name{did_you_mean(name, WRAPPERS)}"
                " (others need a `module:function` factory)",
                "wrappers",
                i,
                "name",
            )
        out.append((name, {k: v for k, v in item.items() if k != "name"}))
    return out


def check_yaml(defn: Any) -> None:
    """Every check of the YAML-only keys that needs no gymnasium."""
    parse_observation(defn.observation)
    parse_wrappers(defn.wrappers)
    modes = ["auto", "mujoco", "attributes", "methods", "replay"]
    if defn.state not in modes:
        raise YamlProblem(
            f"`state: {defn.state}` is not one of {', '.join(modes)}"
            f"{did_you_mean(str(defn.state), modes)}",
            "state",
        )
    if defn.plot is not None:
        if not isinstance(defn.plot, dict) or set(defn.plot) != {"x", "y"}:
            raise YamlProblem("`plot` must be `{x: DIM, y: DIM}` (a name or a position)", "plot")
        names = declared_names(defn.observation)
        for axis in ("x", "y"):
            d = defn.plot[axis]
            if isinstance(d, str) and names and d not in names:
                raise YamlProblem(
                    f"`{d}` names no coordinate of `observation`{did_you_mean(d, names)}",
                    "plot",
                    axis,
                )
            if not isinstance(d, str | int) or isinstance(d, bool):
                raise YamlProblem(
                    "each of `plot.x`, `plot.y` is a name or a position", "plot", axis
                )


def names_code(defn: Any) -> bool:
    """Whether loading ``defn`` imports a module the env file names (a ``module:`` part of
    ``env_id`` that is not a known registering package naming an id, or a ``predicates``
    module): such a file's run opens only with ``--trust-code``."""
    if defn.predicates:
        return True
    env_id = str(defn.env_id)
    if ":" not in env_id:
        return False
    mod, _, attr = env_id.partition(":")
    return not (mod in PLUGINS and "-v" in attr)  # `Name-vN` is no Python attribute


# ------------------------------------------------------------------ when building


def import_plugin(name: str) -> Any:
    """Import a package of :data:`PLUGINS` (quietly: gymnasium-robotics prints a notice about
    Adroit reward versions on import) and register its ids."""
    import contextlib
    import importlib
    import io

    import gymnasium as gym

    with contextlib.redirect_stderr(io.StringIO()):
        mod = importlib.import_module(name)
    if hasattr(gym, "register_envs"):
        gym.register_envs(mod)
    return mod


def registered_hint(env_id: str) -> str:
    """``; did you mean `PACKAGE:ID`?`` when an installed plugin registers ``env_id``."""
    from importlib.util import find_spec

    import gymnasium as gym

    for pkg in PLUGINS:
        if find_spec(pkg) is None:
            continue
        try:
            import_plugin(pkg)
        except Exception:  # a broken plugin gives no hint
            continue
        if env_id in gym.envs.registry:
            return f"; did you mean `{pkg}:{env_id}`? (the package registers it on import)"
    return ""


def apply_wrappers(env: Any, defn: Any) -> Any:
    import gymnasium.wrappers as gw

    for i, (name, kwargs) in enumerate(parse_wrappers(defn.wrappers)):
        if name == "ReshapeObservation" and isinstance(kwargs.get("shape"), list):
            kwargs = {**kwargs, "shape": tuple(kwargs["shape"])}  # YAML has lists, no tuples
        try:
            env = getattr(gw, name)(env, **kwargs)
        except Exception as e:
            raise YamlProblem(
                f"wrapping the env in `{name}` with {kwargs} failed: {type(e).__name__}: {e}",
                "wrappers",
                i,
            ) from e
    return env


def _whole_names(space: Any) -> list[str]:
    """The coordinate names of a whole observation space (no ``observation:`` parts)."""
    from gymnasium import spaces

    if isinstance(space, spaces.Box) and len(space.shape) == 1:
        return [f"obs[{i}]" for i in range(space.shape[0])]
    if isinstance(space, spaces.Dict) and all(
        isinstance(s, spaces.Box) for s in space.spaces.values()
    ):
        return [
            f"{k}[{i}]" for k, sub in space.spaces.items() for i in range(int(np.prod(sub.shape)))
        ]
    if isinstance(space, spaces.Box):
        return [f"obs[{i}]" for i in range(int(np.prod(space.shape)))]
    raise YamlProblem(
        f"the observation space is {space}; dirl needs Box parts (name them with `observation:`)",
        "env_id",
    )


def _part_space(space: Any, p: Any, where: tuple) -> Any:
    """The Box an ``observation:`` part reads: its ``key`` of a Dict space, else the space."""
    from gymnasium import spaces

    if isinstance(space, spaces.Dict):
        if p.key is None:
            keys = list(space.spaces)
            raise YamlProblem(
                f"the observation is a Dict; name a `key` (one of: {', '.join(keys)})",
                *where,
            )
        if p.key not in space.spaces:
            keys = list(space.spaces)
            raise YamlProblem(
                f"the observation has no key `{p.key}`{did_you_mean(p.key, keys)}"
                f" (its keys: {', '.join(keys)})",
                *where,
                "key",
            )
        sub = space.spaces[p.key]
    else:
        if p.key is not None:
            raise YamlProblem(
                f"the observation is a {type(space).__name__}, not a Dict: it "
                "has no keys (leave `key` out)",
                *where,
                "key",
            )
        sub = space
    if not isinstance(sub, spaces.Box):
        raise YamlProblem(f"`{p.key or 'observation'}` is {sub}; dirl reads Box parts only", *where)
    return sub


def _part_index(p: Any, sub: Any, where: tuple) -> np.ndarray:
    """The flat coordinates of ``sub`` an ``observation:`` part selects (``index``)."""
    size = int(np.prod(sub.shape))
    idx = np.arange(size)
    if p.index is not None:
        sl = p.index
        past = YamlProblem(
            f"`index` reaches past the {size} coordinates of `{p.key or 'observation'}`",
            *where,
            "index",
        )
        if isinstance(sl, slice) and any(
            b is not None and not -size <= b <= size for b in (sl.start, sl.stop)
        ):
            raise past
        try:
            idx = idx[p.index] if isinstance(p.index, slice) else idx[list(p.index)]
        except IndexError:
            raise past from None
    if len(idx) == 0:
        raise YamlProblem("`index` selects no coordinate", *where, "index")
    return idx


class Selector:
    """The flat float vector dirl sees, from one observation of the (wrapped) env."""

    def __init__(self, space: Any, value: Any):
        from gymnasium import spaces

        self.space = space
        parts = parse_observation(value)
        self._dict = isinstance(space, spaces.Dict)
        self._flatten_whole = parts is None and not (
            isinstance(space, spaces.Box) and len(space.shape) == 1
        )
        names: list[str] = []
        self._parts: list[tuple[str | None, Any]] = []
        for i, p in enumerate(parts or ()):
            where = ("observation", i)
            idx = _part_index(p, _part_space(space, p, where), where)
            label = p.key or "obs"
            if p.names is not None and len(p.names) != len(idx):
                raise YamlProblem(
                    f"`names` has {len(p.names)} names for {len(idx)} coordinates",
                    *where,
                    "names",
                )
            names += list(p.names or [f"{label}[{j}]" for j in idx])
            self._parts.append((p.key, idx))
        self.names = names if parts is not None else _whole_names(space)
        self.dim = len(self.names)

    def __call__(self, obs: Any) -> np.ndarray:
        if not self._parts:
            if self._dict:
                from gymnasium.spaces import flatten

                return np.asarray(flatten(self.space, obs), dtype=np.float64)
            return np.asarray(obs, dtype=np.float64).reshape(-1)
        out = [
            np.asarray(obs[k] if k is not None else obs, dtype=np.float64).reshape(-1)[idx]
            for k, idx in self._parts
        ]
        return np.concatenate(out) if len(out) > 1 else out[0]


def dim_index(dim: Any, names: Sequence[str], obs_dim: int) -> int:
    """A coordinate given by name or position, as a position."""
    if isinstance(dim, str):
        if dim not in names:
            raise YamlProblem(f"`{dim}` names no observation coordinate{did_you_mean(dim, names)}")
        return list(names).index(dim)
    if not 0 <= int(dim) < obs_dim:
        raise YamlProblem(f"position {dim} is outside the {obs_dim} observation coordinates")
    return int(dim)
