"""Opening a run directory that may not be yours: trust, integrity and consistency checks.

A run directory is input like any other: it may have been damaged, edited, or written by
someone else. Everything here raises :class:`~dirl_cli.core.errors.CheckpointError` (or
:class:`UntrustedCodeError`) naming the file and what to do; nothing is retrained, altered
or evaluated silently. See docs/security.md.

* **Trust** (:func:`require_trust`): a ``kind: gymnasium`` env imports a Python module and
  calls one of its callables, and any env field declared as naming code in any kind
  (:func:`~dirl_cli.core.codefields.code_field`: a Fetch ``gym_id`` ``module:Env-v0``)
  names a module to import, so loading one *from a run
  directory* needs the user's explicit ``--trust-code`` (Hugging Face's
  ``trust_remote_code``); the refusal names the modules and the callable. Nothing is
  imported before this check.
* **Integrity** (:func:`check_hashes`, :func:`check_task_matches`): ``task.yaml`` and ``env.yaml`` must have the
  SHA-256 the record holds (runs written before those keys skip this check), and must
  say what the record says (spec, env definition, settings), so that no command runs a
  run's policies in another world or shows another spec's graph with old estimates.
* **Files** (:func:`check_policy`, :func:`check_states`): tensors must be finite and fit
  the recorded architecture (a positive ``obs_std``), state arrays must have the
  simulator's shape, a float dtype, finite values inside the world where the simulator
  can say (``states_valid``), and the recorded count.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

import numpy as np

from dirl_cli.core.codefields import code_fields
from dirl_cli.core.errors import CheckpointError, UntrustedCodeError
from dirl_cli.envs.defs import EnvDef, GymnasiumEnvDef
from dirl_cli.files.dataclass_yaml import to_plain
from dirl_cli.run import checkpoint as ck
from dirl_cli.run import layout
from dirl_cli.run.record import EdgeRecord, RunManifest
from dirl_cli.run.tensorcheck import FLOATS

TASK_FILE, ENV_FILE = layout.TASK, layout.ENV


def _code_strings(value: Any, out: list[str]) -> None:
    todo = [value]
    while todo:
        v = todo.pop()
        if isinstance(v, str):
            if v:
                out.append(v)
        elif isinstance(v, dict):
            todo.extend(v.values())
        elif isinstance(v, list | tuple):
            todo.extend(v)
        elif dataclasses.is_dataclass(v) and not isinstance(v, type):
            todo.extend(getattr(v, f.name) for f in dataclasses.fields(v))


def _names_code(env: EnvDef) -> list[tuple[str, str]]:
    """(field, string) for every string of ``env`` that names code to import: the strings at
    any depth below a field its dataclass declares with ``code_field`` (an ``id`` field's
    only where it has a ``module:`` part; a plain gym id names a registered env)."""
    found: list[tuple[str, str]] = []
    todo: list[Any] = [env]
    while todo:
        obj = todo.pop()
        declared = code_fields(type(obj))
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if f.name in declared:
                strings: list[str] = []
                _code_strings(v, strings)
                found += [(f.name, s) for s in strings if declared[f.name] != "id" or ":" in s]
            elif dataclasses.is_dataclass(v) and not isinstance(v, type):
                todo.append(v)
    return found


def code_modules(env: EnvDef) -> list[str]:
    """The Python modules ``env`` names (a factory's, a plugin's, a predicates module, a
    ``module:attr`` in its kwargs)."""
    named = [text for _, text in _names_code(env)] + [t for _, t in _kwarg_code(env)]
    return sorted({text.partition(":")[0] for text in named if text})


def _kwarg_code(env: EnvDef) -> list[tuple[str, str]]:
    """kwargs strings naming code (``GymV26Environment-v0``'s ``env_id: "mod:X-v0"``: its
    entry point imports ``mod``), as (field, string)."""
    from dirl_cli.envs.worldfiles import module_refs

    return module_refs(env)


def code_it_runs(env: EnvDef) -> str | None:
    """What loading ``env`` imports and calls, in words; None when it runs no file's code."""
    if isinstance(env, GymnasiumEnvDef):
        from dirl_cli.envs.wrappers import names_code

        # `wrappers` are names from dirl's fixed table of gymnasium wrappers (data); a
        # registered id or PLUGIN:Name-vN imports no module the file names
        rest = [
            (k, v) for k, v in _names_code(env) if k not in ("env_id", "predicates", "wrappers")
        ] + _kwarg_code(env)
        if not names_code(env) and not rest:
            return None
        env_id = str(env.env_id)
        if ":" in env_id:
            mod, _, attr = env_id.partition(":")
            what = f"imports module `{mod}` and calls `{attr}`"
        else:
            what = f"builds gymnasium id `{env_id}`"
        if env.kwargs:
            what += " with kwargs " + ", ".join(f"`{k}`" for k in env.kwargs)
        if env.predicates:
            what += f"; it imports predicates module `{env.predicates}`"
    else:
        what, rest = "", _names_code(env)
    for key, text in rest:
        mod, colon, attr = text.partition(":")
        part = f"`{key}` makes it import module `{mod}`" + (f" (for `{attr}`)" if colon else "")
        what = f"{what}; {part}" if what else part
    return what or None


def require_trust(env: EnvDef, where: Path, trust_code: bool) -> None:
    """Refuse an env that runs code unless the user passed ``--trust-code``."""
    what = code_it_runs(env)
    if what is None or trust_code:
        return
    raise UntrustedCodeError(
        f"{where}: this run's environment is `kind: {env.kind}`: loading it {what}. That "
        "runs Python code named in the run directory, which anyone could have written; "
        "nothing has been imported. If you trust the run's author and those modules, "
        "pass --trust-code"
    )


def task_file_hashes(run_dir: Path) -> dict[str, str]:
    """The ``task_sha256`` and ``env_sha256`` of a run's task.yaml and env.yaml."""
    return {
        "task_sha256": ck.sha256(ck.run_file(run_dir, TASK_FILE)),
        "env_sha256": ck.sha256(ck.run_file(run_dir, ENV_FILE)),
    }


def check_hashes(run_dir: Path, record: RunManifest) -> None:
    """task.yaml and env.yaml must have the hashes the record holds (when it holds them)."""
    for name, want in ((TASK_FILE, record.task_sha256), (ENV_FILE, record.env_sha256)):
        if want is None:
            continue  # a run written before dirl recorded them
        path = ck.run_file(run_dir, name)
        if ck.sha256(path) != want:
            raise CheckpointError(
                f"{path}: changed since training (its SHA-256 is not the one in "
                "manifest.json); the run's policies were learned for the original file: "
                "restore it, or train the edited task in a new run"
            )


def check_task_matches(run_dir: Path, record: RunManifest, task: Any) -> None:
    """The loaded task.yaml/env.yaml say what the record says (spec, env, settings)."""
    tpath, epath = run_dir / TASK_FILE, run_dir / ENV_FILE
    if Path(task.env_path).resolve() != epath.resolve():
        raise CheckpointError(
            f"{tpath}: `env` must name the run's own env.yaml, not {task.env_path}; "
            "the run directory is damaged"
        )
    if record.method != task.train.method:
        raise CheckpointError(
            f"{tpath}: the run's method is {record.method!r} (manifest.json), but its task says"
            f" `train.method: {task.train.method}`; the run directory is damaged (restore the"
            " file, or train the task again in a new run)"
        )
    if record.spec.strip() != task.spec_text.strip():
        raise CheckpointError(
            f"{tpath}: its spec is not the one the run was trained on (manifest.json); "
            "restore it, or train the new spec in a new run"
        )
    changed = _changed(record.env, {"kind": task.env.kind, **to_plain(task.env)})
    if changed:
        raise CheckpointError(
            f"{epath}: not the environment the run was trained in ({', '.join(changed)} "
            "differ from manifest.json); restore it, or train in a new run"
        )
    res = task.resolved()
    for key in ("train", "eval", "seed"):
        if key in record.config and _changed(record.config[key], res[key], key):
            raise CheckpointError(
                f"{tpath}: `{key}` is not what the run was trained with (manifest.json: "
                f"{', '.join(_changed(record.config[key], res[key], key))}); restore it, or "
                "train the edited task in a new run"
            )


def _changed(recorded: Any, now: Any, where: str = "") -> list[str]:
    """Dotted keys whose values differ. A key only one side has is not a change: settings
    added to dirl after a run was written take their defaults when it is read again."""
    if isinstance(recorded, dict) and isinstance(now, dict):
        out: list[str] = []
        for k in recorded:
            if k in now:
                out += _changed(recorded[k], now[k], f"{where}.{k}" if where else str(k))
        return out
    return [] if recorded == now else [where or "value"]


def check_policy(path: Path, policy: Any) -> None:
    """A loaded MLP policy: every tensor finite, ``obs_std`` positive, bounds ordered."""
    arrays = {
        "obs_mean": policy.obs_mean,
        "obs_std": policy.obs_std,
        "act_low": policy.act_low,
        "act_high": policy.act_high,
        **{f"layers.{i}.weight": w for i, w in enumerate(policy.weights)},
        **{f"layers.{i}.bias": b for i, b in enumerate(policy.biases)},
    }
    for name, a in arrays.items():
        if not np.isfinite(a).all():
            raise CheckpointError(
                f"{path}: `{name}` holds NaN or infinite values; the weights are damaged "
                "(restore the file, or train the task again in a new run)"
            )
    d = policy.obs_dim
    if policy.obs_mean.shape != (d,) or policy.obs_std.shape != (d,):
        raise CheckpointError(f"{path}: obs_mean/obs_std do not have obs_dim = {d} entries")
    if (policy.obs_std <= 0).any():
        raise CheckpointError(
            f"{path}: `obs_std` has a zero or negative entry (it divides the observation); "
            "the weights are damaged"
        )
    a = policy.act_dim
    if (
        policy.act_low.shape != (a,)
        or policy.act_high.shape != (a,)
        or (policy.act_low > policy.act_high).any()
    ):
        raise CheckpointError(f"{path}: act_low/act_high are not {a} ordered action bounds")


def check_states(path: Path, states: Any, rec: EdgeRecord, sim: Any = None) -> np.ndarray:
    """A loaded states array of ``rec``: (n, state_dim) floats, finite, in the world (the
    last two where ``sim`` is given and can say)."""
    where = f"{path}: states of edge {rec.key}"
    if not isinstance(states, np.ndarray) or states.dtype not in FLOATS:
        got = getattr(states, "dtype", type(states).__name__)
        raise CheckpointError(f"{where} must be a float array, got {got}")
    dim = sim.state_dim if sim is not None else (states.shape[-1] if states.ndim else 0)
    if states.ndim != 2 or states.shape[1] != dim:
        raise CheckpointError(f"{where} must have shape (n, {dim}), got {states.shape}")
    n = len(states)
    if (rec.reached_states and n != rec.reached_states) or (rec.successes and n == 0):
        raise CheckpointError(
            f"{where}: {n} rows, but the record says {rec.reached_states or 'some'}"
        )
    if not np.isfinite(states).all():
        raise CheckpointError(f"{where} hold NaN or infinite values")
    from dirl_cli.envs.abilities import StateValidity, get

    validity = get(sim, StateValidity)
    if validity is not None and n and not np.asarray(validity.states_valid(states)).all():
        bad = states[np.flatnonzero(~np.asarray(validity.states_valid(states)))[0]]
        raise CheckpointError(
            f"{where}: state {np.array2string(bad, precision=3)} lies outside the world "
            "(in a wall or outside the grid)"
        )
    return states


def verify_saved(run_dir: Path, record: RunManifest, bound: Any, method: Any) -> Any:
    """Every saved file of the run checks out: the folders its method declares lead
    nowhere out of the run, the method's ``verify`` passes (DiRL: each done edge's weights
    and states), and a complete run's final policy loads; returns that policy (None for
    an incomplete run). ``method`` is the run's :class:`~dirl_cli.methods.base.Method`
    (the caller imports it: the registry is plain data and imports no method)."""
    from dirl_cli.core.registry import method_entry

    layout.check_paths(run_dir, method_entry(record.method).folders)
    method.verify(run_dir, record, bound)
    return method.load_policy(run_dir, record, bound) if record.complete else None


def check_output_folder(run_dir: Path, out: Path) -> None:
    """An output folder inside the run (``export/``, the default) must not lead out of it
    through a symlink; a folder elsewhere is the user's own choice."""
    lexical = Path(os.path.abspath(out))
    for base in (Path(os.path.abspath(run_dir)), Path(run_dir).resolve()):
        if lexical == base or base in lexical.parents:
            ck.run_file(run_dir, lexical.relative_to(base))
            return
