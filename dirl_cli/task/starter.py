"""Starter task files for ``dirl init``: a world, a spec to edit, and the defaults as comments."""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from dirl_cli.core.errors import DirlError, did_you_mean


def _defaults_block(kind: str) -> list[str]:
    from dirl_cli.envs.registry import ENV_KINDS

    measured = ENV_KINDS.get(kind)
    train = dict(measured.train) if measured else {}
    algo = train.get("algo", "ars")
    lines = [
        "# Everything below is optional: these are the defaults for this world (the best",
        "# measured settings, docs/benchmarks.md). Uncomment a line to change it.",
        "# train:",
    ]
    lines += [f"#   {k}: {v}" for k, v in train.items()]
    learner = measured.learners.get(algo) if measured else None
    if learner:
        body = ", ".join(f"{k}: {v}" for k, v in learner.items())
        lines.append(f"#   {algo}: {{{body}}}")
    lines += ["# eval:", "#   episodes: 1000", "# seed: 0"]
    return lines


def starter_text(env: str, example: str | None = None) -> str:
    """The text of a new task file for the world ``env`` (a shipped name), optionally copying
    the spec of the shipped example task ``example`` (``group/name``)."""
    from dirl_cli.task.catalog import description, kind, shipped_envs, shipped_task, shipped_tasks

    envs = shipped_envs()
    if example is not None:
        data = yaml.safe_load(shipped_task(example).read_text(encoding="utf-8"))
        env = data["env"]
    elif env not in envs:
        raise DirlError(
            f"no world `{env}` shipped with dirl{did_you_mean(env, envs)} (see `dirl envs`)"
        )
    else:
        same = [p for n, p in shipped_tasks().items() if n.split("/")[0] == env]
        data = yaml.safe_load(same[0].read_text(encoding="utf-8")) if same else None
    env_kind = kind(envs[env])
    lines = [
        "# A dirl task. Edit `spec`, then: dirl show THIS_FILE (the world and the spec's regions),",
        "# dirl check THIS_FILE, dirl train THIS_FILE. The language: docs/language.md.",
        f"env: {env}    # {description(envs[env])}",
    ]
    from dirl_cli.envs.registry import ENV_KINDS

    entry = ENV_KINDS.get(env_kind)
    if entry is not None and entry.hint:  # a line about the kind's predicates
        lines.append(entry.hint)
    spec = data["spec"].strip() if data else ""
    if "\n" in spec:
        lines.append("spec: |")
        lines += ["  " + s for s in spec.splitlines()]
    else:
        lines.append(f"spec: {spec}")
    if data and data.get("predicates"):
        lines.append("predicates:")
        lines += [f"  {k}: {json.dumps(str(v))}" for k, v in data["predicates"].items()]
    if data and data.get("train") and not (entry is not None and entry.train):
        lines.append("# this world has no measured defaults: the example's settings")
        for key in ("train", "eval"):
            if data.get(key):
                lines += yaml.safe_dump({key: data[key]}, sort_keys=False).splitlines()
    else:
        lines += _defaults_block(env_kind)
    return "\n".join(lines) + "\n"


def is_env_path(env: str) -> bool:
    """``--env`` names the user's own env file (a path), not a shipped world."""
    return env.endswith((".yaml", ".yml")) or "/" in env


def user_env_starter(task_path: Path, env_file: str) -> str:
    """A new task file for the user's own env file ``env_file``: checked (built once), its
    predicates listed, and a first spec over the first of them to edit."""
    import os

    from dirl_cli.envs.registry import check_env, predicate_registry
    from dirl_cli.files.yamlio import load_yaml
    from dirl_cli.task.envfile import env_from_yaml

    src = Path(env_file)
    loc = load_yaml(src)
    defn = env_from_yaml(loc)
    check_env(defn, loc)
    decls = list(predicate_registry(defn).decls())
    rel = os.path.relpath(src.resolve(), task_path.resolve().parent)
    lines = [
        "# A dirl task. Edit `spec`, then: dirl probe THIS_FILE (random rollouts: each",
        "# coordinate's range, each atom's values), dirl check THIS_FILE, dirl train THIS_FILE.",
        f"env: {json.dumps(rel)}    # your `{defn.kind}` world",
        "# predicates: " + ", ".join(d.signature() for d in decls),
    ]
    first = decls[0] if decls else None
    if first is not None:
        args = ", ".join("0" for _ in first.params)
        lines.append(f"spec: {first.name}({args})" if first.params else f"spec: {first.name}")
    lines += _defaults_block(defn.kind)
    return "\n".join(lines) + "\n"


def write_starter(path: Path, env: str, example: str | None, force: bool) -> Path:
    if path.suffix not in (".yaml", ".yml"):
        path = path.with_name(path.name + ".yaml")
    if path.exists() and not force:
        raise DirlError(f"{path} already exists (--force overwrites it)")
    if is_env_path(env) and example is None:
        text = user_env_starter(path, env)
    else:
        text = starter_text(env, example)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path
