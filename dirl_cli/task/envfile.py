"""Environment files: YAML -> the env definition dataclass of its ``kind`` (the kinds:
:data:`dirl_cli.envs.registry.ENV_KINDS`), with located errors, and where a task file's
``env:`` names one."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from dirl_cli.core.errors import did_you_mean
from dirl_cli.envs.defs import EnvDef
from dirl_cli.envs.registry import ENV_KINDS, check_env_file
from dirl_cli.files.dataclass_yaml import fill
from dirl_cli.files.paths import check_path_text, probe
from dirl_cli.files.yamlio import Located, load_yaml

WORLD_DEFAULTS = ("train", "eval")
"""Sections an env file may hold for the tasks of its world (a task's own keys win)."""


def load_env_file(path: str | Path) -> EnvDef:
    loc = load_yaml(path)
    return env_from_yaml(loc)


def env_from_yaml(loc: Located) -> EnvDef:
    data = loc.data
    if not isinstance(data, dict):
        raise loc.error("an environment file must be a mapping with at least `kind`")
    kind = data.get("kind")
    if kind is not None and not isinstance(kind, str):
        raise loc.error(f"`kind` must be a name, one of: {', '.join(ENV_KINDS)}", "kind")
    if kind is None:
        raise loc.error(f"missing `kind`; expected one of: {', '.join(ENV_KINDS)}")
    if kind not in ENV_KINDS:
        raise loc.error(
            f"unknown environment kind `{kind}`{did_you_mean(str(kind), ENV_KINDS)}", "kind"
        )
    defn = fill(
        ENV_KINDS[kind].definition, data, loc, skip={"kind", "description", "name", *WORLD_DEFAULTS}
    )
    defn = dataclasses.replace(defn, name=str(data.get("name") or Path(loc.path).stem))
    check_env_file(defn, loc)  # light checks only: no simulator built
    return defn


def find_env_file(name: str, task_path: Path, loc: Located) -> Path:
    """``env: NAME``: a path relative to the task file, else envs/NAME.yaml upwards, else the
    world of that name shipped with dirl."""
    check_path_text(name, loc, "env")
    cands = []
    p = Path(name)
    is_path = p.suffix in (".yaml", ".yml") or "/" in name
    if is_path:
        cands.append(task_path.parent / p)
    else:
        for parent in [task_path.parent.resolve(), *task_path.parent.resolve().parents]:
            cands.append(parent / "envs" / f"{name}.yaml")
        cands.append(Path.cwd() / "envs" / f"{name}.yaml")
    for c in cands:
        resolved, is_file = probe(c, loc, "env")
        if is_file:
            return resolved
    from dirl_cli.task.catalog import shipped_env, shipped_envs

    if not is_path and shipped_env(name) is not None:  # a world shipped with dirl
        return shipped_env(name)
    cands = [probe(c, loc, "env")[0] for c in cands]
    if is_path:  # a path: say where it points, and what is beside it
        from dirl_cli.envs.identity import missing_env_path

        raise loc.error(missing_env_path(name, cands[0], task_path), "env")
    known = {f.stem for c in cands for f in c.parent.glob("*.yaml")} | set(shipped_envs())
    raise loc.error(
        f"environment `{name}` not found (looked for envs/{name}.yaml from the task file upwards"
        f" and among the worlds shipped with dirl: `dirl envs` lists them)"
        f"{did_you_mean(name, known)}",
        "env",
    )
