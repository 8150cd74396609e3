"""``dirl train``: a method end to end, in a run directory that survives interrupts.

This module keeps the run directory's life cycle, through its
:class:`~dirl_cli.run.run.Run`: create it (or resume it), hold its lock, write the
resolved task and env files, start the run record and hand the bound task to the method (:mod:`dirl_cli.methods`; ``train.method``, default ``dirl``), with a
:class:`~dirl_cli.run.callbacks.RunSaver` first among the callbacks so that everything the
method reports is saved before anything else hears of it. A Ctrl-C or a crash marks the
record ``interrupted`` or ``crashed``; the saved edges stay usable by ``--resume``.
"""

from __future__ import annotations

import dataclasses
from datetime import datetime
from pathlib import Path
from typing import Any

from dirl_cli.core.errors import DirlError, TrainingError, UsageError, did_you_mean
from dirl_cli.core.registry import method as get_method
from dirl_cli.core.registry import method_entry
from dirl_cli.methods.base import Method, TrainContext
from dirl_cli.run.callbacks import CallbackList, TrainCallback
from dirl_cli.run.record import RunManifest
from dirl_cli.run.run import Run, env_yaml, new_manifest, resolved_task_yaml
from dirl_cli.task.bind import bind_task
from dirl_cli.task.config import TaskConfig

__all__ = [
    "TrainCallback",
    "default_run_dir",
    "env_yaml",
    "new_manifest",
    "override",
    "resolved_task_yaml",
    "train",
]


def default_run_dir(task: TaskConfig) -> Path:
    return Path("runs") / f"{task.name}-{datetime.now().strftime('%Y%m%d-%H%M%S')}"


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

    Resuming checks the run first (:meth:`~dirl_cli.run.run.Run.task`; ``trust_code``
    allows a ``kind: gymnasium`` env saved in it). Resuming a complete run checks every
    saved edge and changes nothing. ``workers`` > 1 lets the method train that many
    learning problems at once (DiRL: the edges out of a popped vertex); the result does
    not depend on it."""
    if workers < 1:
        raise UsageError("--workers must be at least 1")
    cb = callback or TrainCallback()
    if resume:
        assert run_dir is not None
        run = Run.open(run_dir)
        task = run.task(trust_code=trust_code)
        if run.complete:
            _verify_complete(task, run)
            return run.record
    else:
        assert task is not None
        run = Run.new(run_dir or default_run_dir(task))
        from dirl_cli.task.trial import trial_step

        trial_step(task)  # one reset and step first: a broken world is one line, no run
        run.make()
    try:
        with run.lock():
            if run.record is None:  # another run may have won the race
                run.check_new()
            else:  # re-read under the lock: the record we hold is the one on disk now
                run.reread()
                task = run.task(trust_code=trust_code)
            return _train(task, run, cb, estimate_batch, workers, store)
    except DirlError:
        if run.record is None:  # refused before anything was saved: no folder
            run.discard()
        raise


def _verify_complete(task: TaskConfig, run: Run) -> None:
    """Every saved file of a complete run checks out, its learning curve too (a resume of
    it is a no-op)."""
    run.check_files()
    bound = bind_task(task, recorded=run.record.graph)  # its own legs
    try:
        run.verify(bound, get_method(run.record.method))
    finally:
        bound.close()


def _train(
    task: TaskConfig | None,
    run: Run,
    cb: TrainCallback,
    estimate_batch: int | None,
    workers: int = 1,
    store: Any = None,
) -> RunManifest:
    assert task is not None
    resumed = run.record is not None
    name = run.record.method if resumed else task.train.method
    saver = run.saver(name)
    if resumed:  # a resume: refuse a run that leads out of itself first
        run.check_files()
    bound = bind_task(task, recorded=run.record.graph if resumed else None)  # its own legs
    method: Method = get_method(name)
    try:
        method.check(bound)  # a method that cannot run this task says why
    except BaseException:
        bound.close()
        raise
    if not resumed:
        manifest = run.start(task, bound.graph, saver)
    else:  # a resume: refuse a damaged run before anything is written
        manifest = run.record
        try:
            run.verify(bound, method)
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
        ctx = TrainContext(bound, run.dir, manifest, callbacks, estimate_batch, workers, store)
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
