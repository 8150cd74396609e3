"""Training events, and the one callback that saves: :class:`RunSaver`.

A method does the bookkeeping and reports what happens to a :class:`TrainCallback`
(SB3's ``BaseCallback``): progress displays implement the hooks they want, and
:class:`RunSaver` is the only code that writes into a run directory while training. The
method never prints or saves itself; ``train.train`` puts the saver first in a
:class:`CallbackList`, so a record is on disk before any other callback hears of it.

Events (every one a no-op by default):

* ``on_start(run_dir, graph, resumed)``: training begins (``resumed`` done edges).
* ``on_vertex(u, cost, queue)``, ``on_edge_start(edge, budget, cached)``,
  ``on_iteration(edge, info)``: graph-search progress (methods without a graph
  search call what fits, or nothing).
* ``on_edge_trained(edge, rec, files)``: a policy was learned; the saver writes
  ``files`` (tensors, reached states, log rows) and fills the checksums into ``rec``.
* ``on_tensors(rel, tensors, hashes)``: a method without edges (SPECTRL, TLTL) saves its
  policy or learner state; the saver writes ``run_dir/rel`` and puts its sha256 in ``hashes``.
* ``on_checkpoint(manifest)``: the run record changed; the saver writes manifest.json.
* ``on_curve(row)``: one learning-curve row (env_steps, success, episodes, ci95,
  wall_s); the saver appends it to ``curve.jsonl``.
* ``on_files(files)``: a method without edge records (QRM, CRM, HRM, R-avi) saves its
  tensors and arrays; the saver writes them and fills ``files.sha256``.
* ``on_edge_end(edge, rec)``, ``on_finish(manifest)``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dirl_cli.core.errors import CheckpointError
from dirl_cli.graph import AbstractGraph, Edge
from dirl_cli.run import checkpoint as ck
from dirl_cli.run import layout
from dirl_cli.run.record import EdgeRecord, RunManifest

CURVE_FILE = layout.CURVE
MAX_CURVE_BYTES = 64 * 1024 * 1024
CURVE_KEYS = ("env_steps", "success", "episodes", "ci95", "wall_s")


@dataclass
class EdgeFiles:
    """What a trained policy leaves in the run directory (written by :class:`RunSaver`)."""

    tensors: dict[str, Any]
    states: np.ndarray
    log: list[dict[str, Any]] = field(default_factory=list)


@dataclass
class RunFiles:
    """Files of a method, by path relative to the run directory (written by :class:`RunSaver`,
    which fills ``sha256`` with each file's checksum)."""

    tensors: dict[str, dict[str, Any]] = field(default_factory=dict)
    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    sha256: dict[str, str] = field(default_factory=dict)


class TrainCallback:
    """Progress and saving hooks; all are no-ops here (see the module docstring)."""

    def on_start(self, run_dir: Path, graph: AbstractGraph, resumed: int) -> None: ...

    def on_vertex(self, u: int, cost: float, queue: list[int]) -> None: ...

    def on_edge_start(self, edge: Edge, budget: int, cached: bool) -> None: ...

    def on_iteration(self, edge: Edge, info: dict[str, Any]) -> None: ...

    def on_edge_trained(self, edge: Edge, rec: EdgeRecord, files: EdgeFiles) -> None: ...

    def on_tensors(self, rel: str, tensors: dict[str, Any], hashes: dict[str, str]) -> None: ...

    def on_checkpoint(self, manifest: RunManifest) -> None: ...

    def on_curve(self, row: dict[str, Any]) -> None: ...

    def on_files(self, files: RunFiles) -> None: ...

    def on_edge_end(self, edge: Edge, record: EdgeRecord) -> None: ...

    def on_finish(self, manifest: RunManifest) -> None: ...


class CallbackList(TrainCallback):
    """Several callbacks, each event passed to every one in order."""

    def __init__(self, callbacks: list[TrainCallback]):
        self.callbacks = list(callbacks)

    def _each(self, event: str, *args: Any) -> None:
        for cb in self.callbacks:
            getattr(cb, event)(*args)

    def on_start(self, run_dir, graph, resumed):
        self._each("on_start", run_dir, graph, resumed)

    def on_vertex(self, u, cost, queue):
        self._each("on_vertex", u, cost, queue)

    def on_edge_start(self, edge, budget, cached):
        self._each("on_edge_start", edge, budget, cached)

    def on_iteration(self, edge, info):
        self._each("on_iteration", edge, info)

    def on_edge_trained(self, edge, rec, files):
        self._each("on_edge_trained", edge, rec, files)

    def on_tensors(self, rel, tensors, hashes):
        self._each("on_tensors", rel, tensors, hashes)

    def on_checkpoint(self, manifest):
        self._each("on_checkpoint", manifest)

    def on_curve(self, row):
        self._each("on_curve", row)

    def on_files(self, files):
        self._each("on_files", files)

    def on_edge_end(self, edge, record):
        self._each("on_edge_end", edge, record)

    def on_finish(self, manifest):
        self._each("on_finish", manifest)


class RunSaver(TrainCallback):
    """Writes a run's files: edge policies, states and logs, manifest.json, curve.jsonl,
    a method's tensors and arrays.

    Every file is written inside the run directory or not at all, through one path
    (:meth:`path`): a method's file must lie in one of the method's declared ``folders``
    (:mod:`dirl_cli.run.layout`), and a folder of the run that is a symlink leading out of it
    is refused (:func:`~dirl_cli.run.checkpoint.run_file`), so a resume never writes elsewhere.
    """

    def __init__(self, run_dir: Path, folders: tuple[str, ...] = tuple(layout.FOLDERS)):
        self.run_dir = Path(run_dir)
        self.folders = tuple(folders)

    def check_paths(self) -> None:
        """Refuse up front a run whose files or folders lead out of it (before training)."""
        layout.check_paths(self.run_dir, self.folders)

    def check_curve(self, recorded: int | None = None) -> None:
        """Refuse a resume onto a damaged ``curve.jsonl`` (rows are appended to it): every
        line a JSON object, the last one ended, and at least the ``recorded`` rows the run
        record counted (fewer: rows were lost)."""
        path = layout.run_path(self.run_dir, CURVE_FILE)
        fix = "the run is damaged: restore the file, or train the task again in a new run"
        if not path.exists() and not path.is_symlink():
            if recorded:
                raise CheckpointError(
                    f"{path}: missing, but the run record counts {recorded} learning-curve "
                    f"rows; {fix}"
                )
            return
        try:
            from dirl_cli.files import safeio

            text = safeio.read_bytes(path, MAX_CURVE_BYTES).decode("utf-8")
        except OSError as e:
            raise CheckpointError(
                f"{path}: not a learning curve of at most 64 MiB ({e.strerror or e}); {fix}"
            ) from None
        except UnicodeDecodeError as e:
            raise CheckpointError(f"{path}: unreadable learning curve ({e}); {fix}") from None
        for n, line in enumerate(text.splitlines(keepends=True), 1):
            try:
                row = json.loads(line)
            except (ValueError, RecursionError):  # RecursionError: a line of 10,000 `[`
                row = None
            if not isinstance(row, dict) or not line.endswith("\n"):
                raise CheckpointError(
                    f"{path}:{n}: not a learning-curve row (one JSON object a line); {fix}"
                )
        n = text.count("\n")
        if recorded is not None and n < recorded:
            raise CheckpointError(
                f"{path}: {n} learning-curve rows, but the run record counts {recorded} "
                f"(rows were lost); {fix}"
            )

    def path(self, rel: str) -> Path:
        """``run_dir/rel`` (a run file, or a file in one of the method's folders), its
        folder created, refused if it leads out of the run."""
        if rel not in layout.FILES and not layout.in_folders(rel, self.folders):
            raise ValueError(
                f"{rel}: a method's file must lie in one of its folders "
                f"({', '.join(self.folders) or 'none declared'}) inside the run directory"
            )
        p = layout.run_path(self.run_dir, rel)
        p.parent.mkdir(parents=True, exist_ok=True)
        return layout.run_path(self.run_dir, rel)

    def on_edge_trained(self, edge: Edge, rec: EdgeRecord, files: EdgeFiles) -> None:
        weights, states, log = self.path(rec.weights), self.path(rec.states), self.path(rec.log)
        rec.weights_sha256 = ck.save_tensors(weights, files.tensors)
        rec.states_sha256 = ck.save_array(states, files.states)
        ck.atomic_write_text(log, "".join(json.dumps(row) + "\n" for row in files.log))

    def on_tensors(self, rel: str, tensors: dict[str, Any], hashes: dict[str, str]) -> None:
        files = RunFiles(tensors={rel: tensors})
        self.on_files(files)
        hashes[rel] = files.sha256[rel]

    def on_checkpoint(self, manifest: RunManifest) -> None:
        manifest.curve_rows = self._curve_rows()
        ck.write_json(self.path(layout.MANIFEST), manifest.to_json())

    def _curve_rows(self) -> int:
        path = self.path(CURVE_FILE)
        return path.read_bytes().count(b"\n") if path.is_file() else 0

    def on_curve(self, row: dict[str, Any]) -> None:
        missing = [k for k in CURVE_KEYS if k not in row]
        if missing:
            raise ValueError(f"a learning-curve row needs {', '.join(missing)}")
        path = self.path(CURVE_FILE)
        old = path.read_text(encoding="utf-8") if path.is_file() else ""
        ck.atomic_write_text(path, old + json.dumps(row) + "\n")

    def on_files(self, files: RunFiles) -> None:
        paths = {rel: self.path(rel) for rel in [*files.tensors, *files.arrays]}
        for rel, tensors in files.tensors.items():
            files.sha256[rel] = ck.save_tensors(paths[rel], tensors)
        for rel, arr in files.arrays.items():
            files.sha256[rel] = ck.save_array(paths[rel], arr)

    def write_task(self, task_yaml: str, env_yaml: str) -> None:
        """The resolved task and env files, written when a run directory is created."""
        ck.atomic_write_text(self.path(layout.TASK), task_yaml)
        ck.atomic_write_text(self.path(layout.ENV), env_yaml)


TENSORBOARD_MODULE = "tensorboard"
"""The module that brings the event writer (the ``tensorboard`` extra); it imports no torch."""


def numbers(row: dict[str, Any]) -> dict[str, float]:
    """The scalars of a log or curve row as TensorBoard shows them: every number but the
    x-axis (``env_steps``) and a row's constant ``iterations``; an interval ``[lo, hi]``
    as ``key/low`` and ``key/high``; flags (booleans) and text left out."""
    out: dict[str, float] = {}
    for k, v in row.items():
        if k in ("env_steps", "iterations") or isinstance(v, bool):
            continue
        if isinstance(v, (int, float)):
            out[k] = float(v)
        elif (
            isinstance(v, (list, tuple))
            and len(v) == 2
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)
        ):
            out[f"{k}/low"], out[f"{k}/high"] = float(v[0]), float(v[1])
    return out


def edge_tag(edge: Edge) -> str:
    """The TensorBoard group of one DiRL edge's learner curves."""
    return f"edge u{edge.src}->u{edge.dst}"


def edge_log_steps(rec: EdgeRecord, log: list[dict[str, Any]]) -> list[int]:
    """The x of each row of an edge's log: its env steps, after the env steps of the
    attempts before it (a retried edge's log is its attempts' logs one after another, each
    counting from 0), so an edge's curve runs forward."""
    tries = [int(r["attempt"]) for r in rec.retries]
    if tries != list(range(len(tries))):  # an earlier try kept (a weak path edge's retry)
        kept = rec.env_steps - sum(int(r["env_steps"]) for r in rec.retries)
        cost = {int(r["attempt"]): int(r["env_steps"]) for r in rec.retries}
        before = {a: sum(cost.get(b, kept) for b in range(a)) for a in range(len(tries) + 1)}
        return [before.get(int(row.get("attempt", 0)), 0) + int(row.get("env_steps", 0))
                for row in log]  # fmt: skip
    bounds, offsets, done, spent = [], [], 0, 0
    for r in rec.retries:
        done += int(r["iterations"])
        bounds.append(done)
        offsets.append(spent)
        spent += int(r["env_steps"])
    steps = []
    for i, row in enumerate(log):
        attempt = next((a for a, b in enumerate(bounds) if i < b), len(bounds))
        base = offsets[attempt] if attempt < len(offsets) else spent
        steps.append(base + int(row.get("env_steps", 0)))
    return steps


class TensorBoardWriter(TrainCallback):
    """Writes a run's curves as TensorBoard event files in ``logdir`` while it trains
    (``dirl train --tensorboard DIR``: ``logdir`` is ``DIR/<run name>``), env steps on x:

    * ``edge uS->uD/<field>``: each learner log row of a DiRL (or R-avi) edge, as its
      iterations happen (the rows of ``logs/<edge>.jsonl``: success_rate, mean_return,
      closest, sigma_r, ...), x the edge's own env steps;
    * ``search/edge uS->uD`` (with ``/low``, ``/high``): each edge's estimate and 95%
      interval when the search learns it, and ``search/vertex uN``: the estimate of the
      best path to a vertex when the search pops it, x the run's env steps so far;
      ``search/path``: the chosen path's lower bound when the search ends;
    * ``curve/<field>``: each row of ``curve.jsonl`` (every method: the judged success,
      its interval, episodes, ...), x the row's env steps.

    The writer is the ``tensorboard`` package's own (no torch, no TensorFlow); the caller
    checks the extra is installed first (:func:`dirl_cli.core.extras.missing`).
    """

    def __init__(self, logdir: Path):
        from tensorboard.compat.proto import event_pb2, summary_pb2
        from tensorboard.summary.writer.event_file_writer import EventFileWriter

        self.logdir = Path(logdir)
        self.logdir.mkdir(parents=True, exist_ok=True)
        self._event, self._summary = event_pb2.Event, summary_pb2.Summary
        self._w = EventFileWriter(str(self.logdir), flush_secs=5)
        self.steps = 0  # the run's env steps at its last checkpoint
        self.written: dict[str, int] = {}  # edge key -> log rows written
        self.live: dict[str, int] = {}  # edge key -> rows written live in the current attempt
        self.offset: dict[str, int] = {}  # edge key -> env steps of its earlier attempts
        self.closed = False
        import atexit

        atexit.register(self.close)  # an interrupted run keeps what it wrote

    def scalars(self, values: dict[str, float], step: int) -> None:
        import time

        s = self._summary(
            value=[self._summary.Value(tag=t, simple_value=v) for t, v in values.items()]
        )
        self._w.add_event(self._event(wall_time=time.time(), step=int(step), summary=s))

    def on_edge_start(self, edge, budget, cached):
        self.live[edge.key] = 0

    def on_iteration(self, edge, info):
        step = self.offset.get(edge.key, 0) + int(info.get("env_steps", 0))
        tag = edge_tag(edge)
        self.scalars({f"{tag}/{k}": v for k, v in numbers(info).items()}, step)
        self.live[edge.key] = self.live.get(edge.key, 0) + 1
        self.written[edge.key] = self.written.get(edge.key, 0) + 1

    def on_edge_trained(self, edge, rec, files):
        # rows not heard live: trained in a worker, read from the edge store, or an earlier
        # attempt trained before a resume
        before = len(files.log) - self.live.get(edge.key, 0)
        first = self.written.get(edge.key, 0) - self.live.get(edge.key, 0)
        steps = edge_log_steps(rec, files.log)
        tag = edge_tag(edge)
        for i in range(max(first, 0), before):
            self.scalars({f"{tag}/{k}": v for k, v in numbers(files.log[i]).items()}, steps[i])
        self.written[edge.key] = len(files.log)
        self.live[edge.key] = 0

    def on_checkpoint(self, manifest):
        self.steps = int(manifest.total_env_steps or 0)
        if manifest.status == "complete" and manifest.path_lower_bound is not None:
            self.scalars({"search/path": float(manifest.path_lower_bound)}, self.steps)

    def on_vertex(self, u, cost, queue):
        import math

        prob = math.exp(-cost) if math.isfinite(cost) else 0.0
        self.scalars({f"search/vertex u{u}": prob}, self.steps)

    def on_edge_end(self, edge, record):
        self.offset[edge.key] = int(record.env_steps)
        tag = f"search/{edge_tag(edge)}"
        lo, hi = record.ci95
        self.scalars(
            {tag: float(record.estimate), f"{tag}/low": float(lo), f"{tag}/high": float(hi)},
            self.steps,
        )
        self._w.flush()

    def on_curve(self, row):
        self.scalars({f"curve/{k}": v for k, v in numbers(row).items()}, int(row["env_steps"]))
        self._w.flush()

    def on_finish(self, manifest):
        self.close()

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self._w.close()
