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

from dirl_cli import checkpoint as ck
from dirl_cli import layout
from dirl_cli.errors import CheckpointError
from dirl_cli.graph import AbstractGraph, Edge
from dirl_cli.record import EdgeRecord, RunManifest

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
    (:mod:`dirl_cli.layout`), and a folder of the run that is a symlink leading out of it
    is refused (:func:`~dirl_cli.checkpoint.run_file`), so a resume never writes elsewhere.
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
            from dirl_cli import safeio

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
