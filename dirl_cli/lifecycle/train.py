"""``dirl train``: a method end to end, in a run directory that survives interrupts.

This module keeps the run directory's life cycle: create it (or resume it), hold its lock,
write the resolved task and env files, start the run record and hand the bound task to
the method (:mod:`dirl_cli.methods`; ``train.method``, default ``dirl``), with a
:class:`~dirl_cli.run.callbacks.RunSaver` first among the callbacks so that everything the
method reports is saved before anything else hears of it. A Ctrl-C or a crash marks the
record ``interrupted`` or ``crashed``; the saved edges stay usable by ``--resume``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
from datetime import datetime
from pathlib import Path
from typing import Any

import yaml

from dirl_cli.core.errors import CheckpointError, DirlError, TrainingError, UsageError, did_you_mean
from dirl_cli.core.registry import method as get_method
from dirl_cli.core.registry import method_entry
from dirl_cli.files.dataclass_yaml import to_plain
from dirl_cli.graph import AbstractGraph
from dirl_cli.methods.base import Method, TrainContext
from dirl_cli.run import checkpoint as ck
from dirl_cli.run import layout
from dirl_cli.run.callbacks import CallbackList, RunSaver, TrainCallback
from dirl_cli.run.integrity import task_file_hashes, verify_saved
from dirl_cli.run.record import RunManifest
from dirl_cli.task.bind import bind_task, load_run_task
from dirl_cli.task.config import TaskConfig

__all__ = [
    "TrainCallback",
    "default_run_dir",
    "last_curve_point",
    "new_manifest",
    "override",
    "train",
]


def default_run_dir(task: TaskConfig) -> Path:
    return Path("runs") / f"{task.name}-{datetime.now().strftime('%Y%m%d-%H%M%S')}"


def resolved_task_yaml(task: TaskConfig) -> str:
    res = task.resolved()
    doc = {
        "name": res["name"],
        "env": "env.yaml",
        "spec": task.spec_text,
        **({"predicates": res["predicates"]} if res["predicates"] else {}),
        "train": res["train"],
        "eval": res["eval"],
        "seed": task.seed,
    }
    header = f"# resolved from {task.path} by dirl; `dirl train --resume` reads this file\n"
    return header + yaml.safe_dump(doc, sort_keys=False)


def env_yaml(task: TaskConfig) -> str:
    """The run's copy of the env file, with the env's name written in: a file without
    ``name:`` is named after its stem, and the copy (``env.yaml``) must keep that name."""
    from dirl_cli.envs.identity import named_env_text

    return named_env_text(task.env_path.read_text(encoding="utf-8"), task.env.name)


def new_manifest(task: TaskConfig, graph: AbstractGraph) -> RunManifest:
    return RunManifest(
        name=task.name,
        status="running",
        created=datetime.now().isoformat(timespec="seconds"),
        spec=task.spec_text,
        config=task.resolved(),
        env={"kind": task.env.kind, **to_plain(task.env)},
        graph=graph.to_json(),
        versions=ck.versions(),
        seed=task.seed,
        method=task.train.method,
    )


def override(
    task: TaskConfig,
    *,
    seed: int | None = None,
    episodes_per_edge: int | None = None,
    method: str | None = None,
) -> TaskConfig:
    """The task with command-line overrides (``--seed``, ``--episodes-per-edge``, ``--method``)."""
    if method is not None:
        from dirl_cli.core.registry import METHODS

        if method not in METHODS:
            raise UsageError(f"unknown method `{method}` (--method){did_you_mean(method, METHODS)}")
        if task.train.method != method:  # this method's settings from the task file
            from dirl_cli.task.config import method_settings

            cfg = method_settings(task, method)
            task = dataclasses.replace(
                task, train=dataclasses.replace(task.train, method=method), method_config=cfg
            )
    if seed is not None:
        if seed < 0:
            raise UsageError("--seed must be a non-negative integer")
        task = dataclasses.replace(task, seed=seed)
    if episodes_per_edge is not None:
        if episodes_per_edge < 1:
            raise UsageError("--episodes-per-edge must be at least 1")
        task = dataclasses.replace(
            task, train=dataclasses.replace(task.train, episodes_per_edge=episodes_per_edge)
        )
    return task


_OWN_LEFTOVERS = {layout.LOCK, layout.TASK, layout.ENV}  # a first start killed before its manifest


def _own_temp_file(name: str) -> bool:
    """A temporary file of checkpoint.atomic_write_bytes (``.<name>.<random>.tmp``)."""
    return (
        name.startswith(".")
        and name.endswith(".tmp")
        and name[1:].split(".")[0]
        in (
            "task",
            "env",
        )
    )


def _check_new_run_dir(run_dir: Path) -> None:
    if (run_dir / layout.MANIFEST).exists():
        raise DirlError(f"{run_dir} already holds a run; use `--resume {run_dir}` or another --out")
    if run_dir.exists() and not run_dir.is_dir():
        raise DirlError(f"{run_dir}: --out must be a directory, and this is a file")
    if run_dir.is_dir():
        other = sorted(
            p.name
            for p in run_dir.iterdir()
            if p.name not in _OWN_LEFTOVERS and not _own_temp_file(p.name)
        )
        if other:
            raise DirlError(
                f"{run_dir}: --out is a folder that is not empty and not a run (it holds "
                f"{other[0]!r}{' and more' if len(other) > 1 else ''}); give a new or empty folder"
            )


def train(
    task: TaskConfig | None = None,
    run_dir: Path | None = None,
    *,
    resume: bool = False,
    callback: TrainCallback | None = None,
    estimate_batch: int | None = None,
    trust_code: bool = False,
    workers: int = 1,
    store: Any = None,
) -> RunManifest:
    """Train (or resume) a run; returns the final record. Raises TrainingError if no path.

    ``store`` (a :class:`~dirl_cli.store.EdgeStore`, or None) is the edge store a method
    whose registry entry says ``edge_store`` (DiRL) reads edges from and writes them to;
    any other method never sees it. A resume uses the run's own edges first.

    Resuming checks the run first (:func:`~dirl_cli.task.bind.load_run_task`; ``trust_code``
    allows a ``kind: gymnasium`` env saved in it). Resuming a complete run checks every
    saved edge and changes nothing. ``workers`` > 1 lets the method train that many
    learning problems at once (DiRL: the edges out of a popped vertex); the result does
    not depend on it."""
    if workers < 1:
        raise UsageError("--workers must be at least 1")
    cb = callback or TrainCallback()
    created = False  # whether this call made run_dir
    if resume:
        assert run_dir is not None
        run_dir = Path(run_dir)
        manifest = ck.read_manifest(run_dir)
        task = load_run_task(run_dir, manifest, trust_code=trust_code)
        if manifest.complete:
            _verify_complete(task, run_dir, manifest)
            return manifest
    else:
        assert task is not None
        run_dir = Path(run_dir or default_run_dir(task))
        _check_new_run_dir(run_dir)
        from dirl_cli.task.trial import trial_step

        trial_step(task)  # one reset and step first: a broken world is one line, no run
        manifest = None
        created = not run_dir.exists()
        run_dir.mkdir(parents=True, exist_ok=True)
    try:
        with ck.run_lock(run_dir):
            if manifest is None:  # another run may have won the race
                _check_new_run_dir(run_dir)
            else:  # re-read under the lock: the record we hold is the one on disk now
                manifest = ck.read_manifest(run_dir)
                task = load_run_task(run_dir, manifest, trust_code=trust_code)
            return _train(task, run_dir, manifest, cb, estimate_batch, workers, store)
    except DirlError:
        if manifest is None and created:  # refused before anything was saved: no folder
            _remove_if_only_lock(run_dir)
        raise


def last_curve_point(run_dir: Path) -> dict[str, Any] | None:
    """The last point of a run's learning curve, or None where the run has none (or its
    curve file cannot be read)."""
    from dirl_cli.files import safeio

    try:
        curve = layout.run_path(Path(run_dir), layout.CURVE)
        row = json.loads(safeio.read_bytes(curve, 64 << 20).decode("utf-8").splitlines()[-1])
    except (OSError, ValueError, IndexError, RecursionError, CheckpointError):
        return None
    return row if isinstance(row, dict) else None


def _remove_if_only_lock(run_dir: Path) -> None:
    """Remove a run folder this process made that holds nothing but its lock file."""
    with contextlib.suppress(OSError):
        if [p.name for p in run_dir.iterdir()] == [ck.LOCK_FILE]:
            (run_dir / ck.LOCK_FILE).unlink()
            run_dir.rmdir()


def _verify_complete(task: TaskConfig, run_dir: Path, manifest: RunManifest) -> None:
    """Every saved file of a complete run checks out, its learning curve too (a resume of
    it is a no-op)."""
    saver = RunSaver(run_dir, method_entry(manifest.method).folders)
    saver.check_paths()
    saver.check_curve(manifest.curve_rows)
    bound = bind_task(task)
    try:
        verify_saved(run_dir, manifest, bound, get_method(manifest.method))
    finally:
        bound.close()


def _train(
    task: TaskConfig | None,
    run_dir: Path,
    manifest: RunManifest | None,
    cb: TrainCallback,
    estimate_batch: int | None,
    workers: int = 1,
    store: Any = None,
) -> RunManifest:
    assert task is not None
    name = task.train.method if manifest is None else manifest.method
    saver = RunSaver(run_dir, method_entry(name).folders)
    if manifest is not None:  # a resume: refuse a run that leads out of itself first
        saver.check_paths()
        saver.check_curve(manifest.curve_rows)
    bound = bind_task(task)
    method: Method = get_method(name)
    try:
        method.check(bound)  # a method that cannot run this task says why
    except BaseException:
        bound.close()
        raise
    if manifest is None:
        saver.write_task(resolved_task_yaml(task), env_yaml(task))
        manifest = new_manifest(task, bound.graph)
        hashes = task_file_hashes(run_dir)
        manifest.task_sha256, manifest.env_sha256 = hashes["task_sha256"], hashes["env_sha256"]
        from dirl_cli.envs.worldfiles import digests

        manifest.world_files = digests(task.env) or None
    else:  # a resume: refuse a damaged run before anything is written
        try:
            verify_saved(run_dir, manifest, bound, method)
        except BaseException:
            bound.close()
            raise
        if manifest.complete:  # finished while we waited for the lock
            bound.close()
            return manifest
    callbacks = CallbackList([saver, cb])
    prior = manifest.status
    manifest.status = "running"
    try:
        if not method_entry(name).edge_store:
            store = None
        ctx = TrainContext(bound, run_dir, manifest, callbacks, estimate_batch, workers, store)
        return method.train(ctx)
    except KeyboardInterrupt:
        manifest.status = "interrupted"
        saver.on_checkpoint(manifest)
        raise
    except TrainingError:
        raise  # the method saved its own outcome (a search that found no path)
    except DirlError:  # a refusal (a damaged saved edge): the run stays as it was
        manifest.status = prior if prior in ("interrupted", "crashed", "failed") else "crashed"
        saver.on_checkpoint(manifest)
        raise
    except Exception:
        manifest.status = "crashed"  # saved edges stay usable by --resume
        saver.on_checkpoint(manifest)
        raise
    finally:
        bound.close()
