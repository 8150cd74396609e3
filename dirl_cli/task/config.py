"""Task files: YAML -> typed dataclasses, with located errors (env files:
:mod:`dirl_cli.task.envfile`; positions of a spec inside a file: :mod:`dirl_cli.files.specpos`).

A task file::

    env: rooms9                # envs/NAME.yaml (searched upwards from the task file), a world
                               # shipped with dirl (`dirl envs`), or a path
    spec: reach(2,0); reach(0,0)   # or spec_file: phi1.spectrl
    predicates: {top_left: "reach(2, 0)"}   # optional aliases usable in the spec
    train: {algo: ars, episodes_per_edge: 30000, steps_per_edge: 21, estimate_episodes: 500,
            ars: {...}}
    eval: {episodes: 1000, horizon: 150}
    seed: 0

Only ``env`` and the spec are required.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

from dirl_cli.core.errors import did_you_mean
from dirl_cli.core.limits import (
    EPISODES_WHY,
    MAX_EPISODES,
    MAX_ROLLOUTS,
    MAX_SEED,
    MAX_STEPS,
    ROLLOUTS_WHY,
    STATES_PER_COORD,
    STEPS_WHY,
)
from dirl_cli.core.registry import DEFAULT_METHOD, LEARNERS, METHODS
from dirl_cli.envs.defs import EnvDef
from dirl_cli.files.alias_budget import check_alias_budget
from dirl_cli.files.dataclass_yaml import Range, fill_checked, to_plain
from dirl_cli.files.paths import check_path_text, probe
from dirl_cli.files.specpos import relocate, spec_origin
from dirl_cli.files.yamlio import MAX_BYTES, Located, load_yaml
from dirl_cli.spec.ast import Atom, Spec, rebuild
from dirl_cli.spec.parser import parse_predicate, parse_spec
from dirl_cli.task.envfile import WORLD_DEFAULTS, env_from_yaml, find_env_file, load_env_file

__all__ = [  # the env file and spec position readers stay importable from here
    "EvalConfig",
    "TaskConfig",
    "TrainConfig",
    "env_from_yaml",
    "find_env_file",
    "load_env_file",
    "load_task",
    "method_settings",
    "relocate",
    "spec_origin",
]


@dataclass
class TrainConfig:
    """How every edge is learned and estimated."""

    method: str = DEFAULT_METHOD
    """How the spec becomes learning problems and a policy (`dirl_cli.core.registry.METHODS`;
    default `dirl`, the lazy graph search)."""
    algo: str = "ars"
    """Learner (`dirl_cli.algos.LEARNERS`): `ars` (Augmented Random Search, V2-t), `td3`, or
    `dqn` (Double DQN, Discrete actions only);
    its settings go under `train.<algo>` (e.g. `train.ars: {directions: 30}`)."""
    episodes_per_edge: Annotated[int, Range(1, MAX_EPISODES, why=EPISODES_WHY)] = 30000
    """Training budget of one edge, in episodes (the paper's k); early stopping may use fewer."""
    steps_per_edge: Annotated[int, Range(1, MAX_STEPS, why=STEPS_WHY)] = 21
    """Step limit of one edge episode (the paper says 20; its code runs 21, which we keep)."""
    estimate_episodes: Annotated[int, Range(1, MAX_ROLLOUTS, why=ROLLOUTS_WHY)] = 500
    """Fresh rollouts that estimate an edge's success probability (and store reach states)."""
    violation_penalty: Annotated[float, Range(-1e9, 1e9)] = 0.0
    """Extra reward added once at the step an episode's safety is lost for good. The episode
    then ends and that step's reward is charged for each remaining step, as if the agent
    stayed there (measured: more reliable than any one-off penalty; see docs/benchmarks.md)."""
    violation_worst: bool | None = None
    """Charge each remaining step of an episode that lost safety for good the least reward
    any step can earn (the target's and safe set's lowest values over the observation
    space's bounds, `dirl_cli/methods/edges.py`, `violation_floor`) instead of the
    violating step's own reward, so a rollout that stays safe longer scores higher. None
    (the default): on in a world whose actions are Discrete (CartPole's `ensuring upright`
    learns only with it), off elsewhere (an obstacle to skirt learns slower with it)."""
    edge_retries: Annotated[int, Range(0, 100)] = 3
    """Fresh-seed restarts of an edge whose learner gave up before any training rollout
    succeeded, whatever the learner (only while its target is reachable, where the world can
    tell: its ``Reachability``; rooms: by open doors through its safe set): the first two on
    the budget the earlier tries left, each later one on a budget of its own at twice the
    previous noise (`dirl_cli/methods/edges.py`, `retry_budget`). Also the most retries of an
    edge of a found path below `path_target`."""
    path_target: Annotated[float, Range(0, 1)] = 0.95
    """The success the found path's estimate (the product of its edges' estimates, the
    paper's Theorem 3.2 bound) should reach. Below it, DiRL retries the first edge of the
    path whose estimate is below its share of the target (`path_target ** (1 / the path's
    edges)`) and whose learner stopped short of its own bar (its budget spent, a plateau, or
    giving up), while `edge_retries` are left and its latest retry did not lose: on a budget
    of its own, with a value learner where the task learns with ARS (DQN on a Discrete
    world, TD3 on a continuous one, `weak_retry_learner`), else at the learner's noise times
    2 ** (the tries before it); the better try is kept and the search runs again
    (`dirl_cli/methods/edges.py`, `weak_path_edge`). A path that reaches it retries nothing;
    0 never retries an edge that succeeds."""
    route_reward: bool = True
    """In a world that can shape a route (its ``RouteShaping``; rooms: through the doors and
    around the safe set's boxes, `dirl_cli/envs/rooms/route.py`), shape an edge's reach
    reward along the route where the straight way is blocked; elsewhere it has no effect
    (and is not part of an edge's key)."""
    route_horizon: bool = False
    """Where the world knows its routes (its ``RouteLength``; rooms): an edge whose shortest
    route from its start states needs more than 1.1 x `steps_per_edge` steps at full speed
    gets 1.3 x the route's steps as its own step limit, recorded per edge (`steps_per_edge`
    in the run's edge record); other edges keep `steps_per_edge`. On by default in rooms
    unless the task file sets `steps_per_edge`."""


@dataclass
class EvalConfig:
    """How `dirl eval` judges the final path policy."""

    episodes: Annotated[int, Range(1, MAX_ROLLOUTS, why=ROLLOUTS_WHY)] = 1000
    """Rollouts from the start distribution."""
    horizon: Annotated[int, Range(1, MAX_STEPS, why=STEPS_WHY)] | None = None
    """Steps per rollout (paper: 150 for 9 rooms, 180 for 16 rooms, 200 for Fetch); default:
    steps_per_edge x (edges on the longest path) ."""


@dataclass
class TaskConfig:
    """A resolved task file."""

    path: Path
    text: str
    env_path: Path
    env: EnvDef
    spec_text: str
    spec: Spec  # aliases expanded
    predicates: dict[str, str]
    train: TrainConfig
    learner: Any  # the algo's config dataclass, filled from train.<algo>
    eval: EvalConfig
    seed: int
    name: str
    description: str = ""
    method_config: Any = None  # the method's config dataclass (train.<method>), if it has one
    spec_path: Path | None = None  # the file whose coordinates the AST positions are in
    spec_source: str = ""  # that file's text (for carets in errors)
    time_scale: str = (
        ""  # where `train.steps_per_edge` came from when the world's time scale set it
    )

    def resolved(self) -> dict[str, Any]:
        """The resolved configuration, JSON-able, as written into every run directory."""
        train = to_plain(self.train)
        if self.method_config is not None:
            train[self.train.method] = to_plain(self.method_config)
        train[self.train.algo] = to_plain(self.learner)
        return {
            "name": self.name,
            "task_file": str(self.path),
            "env_file": str(self.env_path),
            "spec": self.spec_text,
            "predicates": dict(self.predicates),
            "train": train,
            "eval": to_plain(self.eval),
            "seed": self.seed,
        }


# ------------------------------------------------------------------ task files


def _expand_aliases(spec, aliases: dict[str, Any], loc: Located):
    """Replace zero-argument atoms named like an alias by the alias's predicate. Each alias is
    expanded once, after the aliases it names (bounded first: no cycle, size or depth bomb)."""
    order = check_alias_budget(
        spec, aliases, lambda msg, name: loc.error(msg, *(("predicates", name) if name else ()))
    )
    done: dict[str, Any] = {}

    def expand(p):
        if not isinstance(p, Atom) or p.args or p.name not in aliases:
            return p
        return done[p.name]

    for name in order:
        done[name] = rebuild(aliases[name], leaf=expand)
    return rebuild(spec, leaf=expand)


TASK_KEYS = [
    "env",
    "spec",
    "spec_file",
    "predicates",
    "train",
    "eval",
    "seed",
    "name",
    "description",
]


def load_task(path: str | Path, loc: Located | None = None, *, saved: bool = False) -> TaskConfig:
    """Read and resolve a task file: env file, spec, aliases, learner config (``loc``: the
    file already parsed, so it is not parsed twice; ``saved``: a run's own ``task.yaml``,
    which records every setting, :func:`_load_train`)."""
    path = Path(path)
    loc = loc if loc is not None else load_yaml(path)
    data = loc.data
    if not isinstance(data, dict):
        raise loc.error("a task file must be a mapping with at least `env` and `spec`")
    for k in data:
        if k not in TASK_KEYS:
            raise loc.error(f"unknown key `{k}`{did_you_mean(str(k), TASK_KEYS)}", k, key=True)
    if "env" not in data:
        raise loc.error(
            "missing required key `env` (the name of a file in envs/, e.g. `env: rooms9`)"
        )
    if not isinstance(data["env"], str):
        raise loc.error("`env` must be a string naming a file in envs/", "env")
    env_path = find_env_file(data["env"], path, loc)
    env_loc = load_yaml(env_path)
    env = env_from_yaml(env_loc)
    data = _with_world_defaults(data, env_loc, env.kind)
    data, time_scale = _with_time_scale(data, env)

    spec_text, spec, spec_path, spec_source = _load_spec(data, loc, path)
    aliases_raw = data.get("predicates") or {}
    spec = _expand_aliases(spec, _load_aliases(aliases_raw, loc), loc)
    train, learner, method_cfg = _load_train(data, loc, env.kind, saved)
    ev = _load_eval(data, loc)
    seed = data.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed <= MAX_SEED:
        raise loc.error("`seed` must be a non-negative integer below 2**63", "seed")
    name = data.get("name") or _default_name(path)
    return TaskConfig(
        path=path,
        text=loc.text,
        env_path=env_path,
        env=env,
        spec_text=spec_text.strip(),
        spec=spec,
        predicates={k: str(v) for k, v in aliases_raw.items()},
        train=train,
        learner=learner,
        eval=ev,
        seed=seed,
        name=str(name),
        description=str(data.get("description") or ""),
        spec_path=spec_path,
        spec_source=spec_source,
        method_config=method_cfg,
        time_scale=time_scale,
    )


def _with_time_scale(data: dict, env: EnvDef) -> tuple[dict, str]:
    """``train.steps_per_edge`` from the world's :class:`~dirl_cli.envs.abilities.TimeScale`
    when neither the task, its env file nor its kind's measured defaults set it; with the
    line that says so ("" when it did not)."""
    from dirl_cli.envs.registry import ENV_KINDS

    kind = ENV_KINDS.get(env.kind)
    train = data.get("train")
    if kind is None or "steps_per_edge" in kind.train:
        return data, ""
    if train is not None and (not isinstance(train, dict) or "steps_per_edge" in train):
        return data, ""
    from dirl_cli.envs.abilities import TimeScale, get

    scale = get(env, TimeScale)
    if scale is None:
        return data, ""
    steps = int(scale.steps_per_edge())
    out = dict(data)
    kept = {k: kind.train[k] for k in ("route_horizon",) if k in kind.train}  # a default's steps
    out["train"] = {**kept, **(train or {}), "steps_per_edge": steps}
    return out, f"train.steps_per_edge: {steps}, the world's time scale ({scale.describe()})"


def _load_spec(data: dict, loc: Located, path: Path):
    """(text, AST in file coordinates, the file the positions refer to, its text)."""
    if ("spec" in data) == ("spec_file" in data):
        raise loc.error(
            "give exactly one of `spec` (inline text) and `spec_file` (a .spectrl path)",
            "spec" if "spec" in data else (),
        )
    if "spec" in data:
        if not isinstance(data["spec"], str):
            raise loc.error(
                "`spec` must be SPECTRL text (quote it if YAML reads it otherwise)", "spec"
            )
        text = data["spec"]
        origin = spec_origin(loc, ("spec",), text)
        return text, relocate(parse_spec(text, origin=origin), origin), path, loc.text
    if not isinstance(data["spec_file"], str):
        raise loc.error("`spec_file` must be a path", "spec_file")
    check_path_text(data["spec_file"], loc, "spec_file")
    sp, is_file = probe(path.parent / data["spec_file"], loc, "spec_file")
    if not is_file:
        raise loc.error(
            f"spec file `{data['spec_file']}` not found next to the task file", "spec_file"
        )
    try:
        if sp.stat().st_size > MAX_BYTES:
            raise loc.error(f"spec file `{data['spec_file']}` is larger than 4 MiB", "spec_file")
        text = sp.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise loc.error(f"spec file `{data['spec_file']}` is not UTF-8 text", "spec_file") from None
    except OSError as e:
        raise loc.error(
            f"cannot read spec file `{data['spec_file']}`: {e.strerror}", "spec_file"
        ) from None
    return text, parse_spec(text, path=sp), sp, text


def _load_aliases(raw: Any, loc: Located) -> dict[str, Any]:
    if not isinstance(raw, dict):
        raise loc.error("`predicates` must map names to predicate text", "predicates")
    aliases = {}
    for name, text in raw.items():
        if not isinstance(name, str) or not name.isidentifier():
            raise loc.error(
                f"predicate alias `{name}` is not a valid name", "predicates", name, key=True
            )
        if not isinstance(text, str):
            raise loc.error(f"predicate alias `{name}` must be predicate text", "predicates", name)
        origin = spec_origin(loc, ("predicates", name), text)
        aliases[name] = relocate(parse_predicate(text, origin=origin), origin)
    return aliases


def unused_algo(train: TrainConfig, kind: str) -> tuple[str, ...] | None:
    """The learners ``train.method`` learns with where it does not learn with ``train.algo``
    (:attr:`MethodEntry.learners`); None where it does, or where the algo is the world
    ``kind``'s default (which every run's ``task.yaml`` records)."""
    from dirl_cli.task.defaults import with_defaults

    allowed = METHODS[train.method].learners
    if allowed is None or train.algo in allowed:
        return None
    if train.algo == with_defaults(kind, None).get("algo", "ars"):
        return None
    return tuple(allowed)


def _load_train(
    data: dict, loc: Located, kind: str, saved: bool = False
) -> tuple[TrainConfig, Any, Any]:
    """The train section over the measured defaults of the env ``kind``
    (:mod:`dirl_cli.task.defaults`), the chosen learner's config and the chosen method's config
    (other learners' settings are kept in the file but unused). A file that names both a
    ``train.method`` and a ``train.algo`` it does not learn with
    (:attr:`MethodEntry.learners`) is refused, unless the algo is the world's default (which
    a run's ``task.yaml`` records) or the file is a run's ``saved`` task (runs written
    before the refusal open)."""
    from dirl_cli.task.defaults import with_defaults

    raw = with_defaults(kind, data.get("train"))
    sections = set(LEARNERS) | set(METHODS)
    train = fill_checked(TrainConfig, raw, loc, ("train",), skip=sections)
    if train.algo not in LEARNERS:
        raise loc.error(
            f"unknown algorithm `{train.algo}`{did_you_mean(train.algo, LEARNERS)}", "train", "algo"
        )
    if train.method not in METHODS:
        raise loc.error(
            f"unknown method `{train.method}`{did_you_mean(train.method, METHODS)}",
            "train",
            "method",
        )
    own = loc.data.get("train") if isinstance(loc.data, dict) else None  # this file's own
    if (
        not saved
        and isinstance(own, dict)
        and "algo" in own
        and "method" in own  # (a file for several methods, `--method`, a sweep: no)
        and (allowed := unused_algo(train, kind)) is not None
    ):
        raise loc.error(
            f"`train.algo: {train.algo}` is not used by `method: {train.method}`, which learns "
            f"with {' or '.join(allowed)} (its settings: `train.{train.method}`); remove "
            "`algo`, or use `method: dirl`",
            "train",
            "algo",
        )
    raw = raw if isinstance(raw, dict) else {}
    for name in sections:
        if name in raw and raw[name] is not None and not isinstance(raw[name], dict):
            raise loc.error(f"`train.{name}` must be a mapping of settings", "train", name)
    section = dict(raw.get(train.algo) or {})
    if section.get("episodes", train.episodes_per_edge) == train.episodes_per_edge:
        section.pop("episodes", None)  # the same budget said twice (older task files)
    else:
        raise loc.error(
            f"set the budget with `train.episodes_per_edge`, not `train.{train.algo}.episodes`",
            "train",
            train.algo,
            "episodes",
            key=True,
        )
    learner = fill_checked(LEARNERS[train.algo].config_class(), section, loc, ("train", train.algo))
    states = (train.steps_per_edge + 1) * 2 * getattr(learner, "directions", 0)
    if states > STATES_PER_COORD:  # ARS keeps every state of an iteration's rollouts
        raise loc.error(
            f"`steps_per_edge` x 2 x `directions` = {states:,} states per ARS iteration; "
            f"at most {STATES_PER_COORD:,} (each a float64 per observation coordinate)",
            "train",
            "steps_per_edge",
        )
    mcls = METHODS[train.method].config_class()
    method_cfg = (
        None
        if mcls is None
        else fill_checked(mcls, raw.get(train.method), loc, ("train", train.method))
    )
    for name, entry in METHODS.items():  # the other methods' sections: a typo is found now,
        other = entry.config_class()  # not when `--method` picks it (light classes only)
        if name != train.method and other is not None and raw.get(name) is not None:
            fill_checked(other, raw[name], loc, ("train", name))
    return train, learner, method_cfg


def method_settings(task: TaskConfig, method: str) -> Any:
    """Method ``method``'s settings from the task file's ``train.<method>`` section (its
    defaults where there is none; None for a method without settings), checked like
    :func:`load_task` checks the chosen method's (``--method`` naming another method)."""
    mcls = METHODS[method].config_class()
    if mcls is None:
        return None
    loc = load_yaml(task.path)
    train = loc.data.get("train") if isinstance(loc.data, dict) else None
    section = train.get(method) if isinstance(train, dict) else None
    if section is not None and not isinstance(section, dict):
        raise loc.error(f"`train.{method}` must be a mapping of settings", "train", method)
    return fill_checked(mcls, section, loc, ("train", method))


def _load_eval(data: dict, loc: Located) -> EvalConfig:
    ev = fill_checked(EvalConfig, data.get("eval"), loc, ("eval",))
    states = ev.episodes * ((ev.horizon or 0) + 1)
    if states > STATES_PER_COORD:  # eval keeps every trajectory for the plots
        raise loc.error(
            f"`episodes` x (`horizon` + 1) = {states:,} states; at most {STATES_PER_COORD:,} "
            "(eval keeps every trajectory, a float64 per observation coordinate)",
            "eval",
            "horizon",
        )
    return ev


def _with_world_defaults(data: dict, env_loc: Located, kind: str) -> dict:
    """The task's mapping with its env file's ``train:``/``eval:`` under its own, key by key
    (a learner's section too); each section is checked first where the env file says it."""
    world = env_loc.data if isinstance(env_loc.data, dict) else {}
    if not any(world.get(k) is not None for k in WORLD_DEFAULTS):
        return data
    out = dict(data)
    for key in WORLD_DEFAULTS:
        base = world.get(key)
        if base is None:
            continue
        if not isinstance(base, dict):
            raise env_loc.error(f"`{key}` must be a mapping of settings for the world's tasks", key)
        if key == "train":
            _load_train({"train": base}, env_loc, kind)
        else:
            _load_eval({"eval": base}, env_loc)
        own = data.get(key)
        if own is None:
            out[key] = dict(base)
        elif isinstance(own, dict):
            merged = dict(base)
            for k, v in own.items():
                if isinstance(v, dict) and isinstance(merged.get(k), dict):
                    merged[k] = {**merged[k], **v}
                else:
                    merged[k] = v
            out[key] = merged
    return out


def _default_name(path: Path) -> str:
    parent = path.parent.name
    return f"{parent}-{path.stem}" if parent and parent not in (".", "specs") else path.stem
