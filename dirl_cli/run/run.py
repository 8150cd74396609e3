"""One run directory as an object: :class:`Run`, the only way into a run from outside ``run/``.

* a new run: :meth:`Run.new` refuses to clobber (a run, a file, a folder that is not
  empty), :meth:`Run.make` creates the folder, :meth:`Run.start` writes ``task.yaml`` and
  ``env.yaml`` and starts the record (with their hashes and the world's files);
* an existing run: :meth:`Run.open` reads its checked record, :meth:`Run.task` its saved
  task after the trust and integrity checks (nothing is unpickled, and nothing the run
  names is imported without ``trust_code``), :meth:`Run.verify` its saved files, and
  :meth:`Run.check_files` what a resume appends to;
* saving: :meth:`Run.saver`, the :class:`~dirl_cli.run.callbacks.RunSaver` that writes
  every file atomically, inside the method's folders, under :meth:`Run.lock`;
* reading for views: :meth:`Run.file` (any file of the run, refused when a symlink leads
  out of it), :attr:`Run.curve_file`, :attr:`Run.task_file`, :attr:`Run.env_file`,
  :meth:`Run.last_curve_row`.

The pieces it is made of stay in their modules (``layout``, ``record``, ``checkpoint``,
``integrity``, ``callbacks``) for the methods, which read and write their own files.
"""

from __future__ import annotations

import contextlib
import json
from datetime import datetime
from pathlib import Path
from typing import Any

from dirl_cli.core.errors import CheckpointError, DirlError
from dirl_cli.run import checkpoint as ck
from dirl_cli.run import integrity, layout
from dirl_cli.run.callbacks import MAX_CURVE_BYTES, RunSaver
from dirl_cli.run.record import RunManifest

_OWN_LEFTOVERS = {layout.LOCK, layout.TASK, layout.ENV}  # a first start killed before its manifest


def _own_temp_file(name: str) -> bool:
    """A temporary file of checkpoint.atomic_write_bytes (``.<name>.<random>.tmp``)."""
    return (
        name.startswith(".") and name.endswith(".tmp") and name[1:].split(".")[0] in ("task", "env")
    )


def resolved_task_yaml(task: Any) -> str:
    """The run's ``task.yaml``: the task resolved (every setting written out)."""
    import yaml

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


def env_yaml(task: Any) -> str:
    """The run's copy of the env file, with the env's name written in: a file without
    ``name:`` is named after its stem, and the copy (``env.yaml``) must keep that name."""
    from dirl_cli.envs.identity import named_env_text

    return named_env_text(task.env_path.read_text(encoding="utf-8"), task.env.name)


def new_manifest(task: Any, graph: Any) -> RunManifest:
    """The record of a run of ``task`` that starts now (status ``running``)."""
    from dirl_cli.files.dataclass_yaml import to_plain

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


class Run:
    """A run directory ``dir`` and its record (None until a new run starts, or when made
    with the bare constructor, which reads nothing)."""

    def __init__(self, run_dir: str | Path, record: RunManifest | None = None):
        self.dir = Path(run_dir)
        self.record = record
        self.created = False
        """Whether :meth:`make` created the folder (so :meth:`discard` may remove it)."""

    # ------------------------------------------------------------------ a new run

    @classmethod
    def new(cls, run_dir: str | Path) -> Run:
        """A run to be written in ``run_dir``: refused (DirlError) where that already holds
        a run, is a file, or is a folder holding anything but a killed first start's files."""
        run = cls(run_dir)
        run.check_new()
        return run

    def check_new(self) -> None:
        """Refuse a folder that is not new (:meth:`new`; again under the lock: another run
        may have won the race)."""
        run_dir = self.dir
        if (run_dir / layout.MANIFEST).exists():
            raise DirlError(
                f"{run_dir} already holds a run; use `--resume {run_dir}` or another --out"
            )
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
                    f"{other[0]!r}{' and more' if len(other) > 1 else ''}); give a new or empty "
                    "folder"
                )

    def make(self) -> None:
        """Create the folder (and its parents)."""
        self.created = not self.dir.exists()
        self.dir.mkdir(parents=True, exist_ok=True)

    def discard(self) -> None:
        """Remove the folder :meth:`make` created when it holds nothing but its lock file
        (a run refused before anything was saved leaves no folder)."""
        if not self.created:
            return
        with contextlib.suppress(OSError):
            if [p.name for p in self.dir.iterdir()] == [layout.LOCK]:
                (self.dir / layout.LOCK).unlink()
                self.dir.rmdir()

    def start(self, task: Any, graph: Any, saver: RunSaver) -> RunManifest:
        """Write the resolved ``task.yaml`` and ``env.yaml`` (through ``saver``) and start
        the record: their hashes, the files the world names; it is written at the method's
        first checkpoint."""
        saver.write_task(resolved_task_yaml(task), env_yaml(task))
        record = new_manifest(task, graph)
        hashes = integrity.task_file_hashes(self.dir)
        record.task_sha256, record.env_sha256 = hashes["task_sha256"], hashes["env_sha256"]
        from dirl_cli.envs.worldfiles import digests

        record.world_files = digests(task.env) or None
        self.record = record
        return record

    # ------------------------------------------------------------------ an existing run

    @classmethod
    def open(cls, run_dir: str | Path) -> Run:
        """The run in ``run_dir`` with its checked, typed record (CheckpointError naming the
        file when it is missing or damaged)."""
        return cls(run_dir, ck.read_manifest(Path(run_dir)))

    @property
    def has_record(self) -> bool:
        """Whether the folder holds a run record (nothing is read)."""
        return (self.dir / layout.MANIFEST).exists()

    def reread(self) -> RunManifest:
        """The record read again (under the lock: the one on disk now)."""
        self.record = ck.read_manifest(self.dir)
        return self.record

    def _opened(self) -> RunManifest:
        if self.record is None:
            raise ValueError(f"{self.dir}: the run has no record yet (Run.open reads it)")
        return self.record

    @property
    def complete(self) -> bool:
        return self._opened().complete

    def state(self) -> str:
        """The run's real state (a "running" run whose lock nobody holds: "interrupted")."""
        return ck.run_state(self.dir, self._opened())

    def state_hint(self) -> str:
        """What an incomplete run is and what to do about it, in words."""
        return ck.state_hint(self.dir, self._opened())

    def task(self, *, trust_code: bool = False) -> Any:
        """The resolved task saved in the run, checked against its record.

        In this order: task.yaml and env.yaml are the run's own files (no symlink out of
        the run); an env that names code needs ``trust_code`` (nothing is imported
        before); both files have the SHA-256 the record holds; then the task loads and
        must say what the record says (spec, env, settings, graph)."""
        import dataclasses

        from dirl_cli.envs import worldfiles
        from dirl_cli.envs.identity import recorded_name
        from dirl_cli.task.bind import task_graph
        from dirl_cli.task.config import load_env_file, load_task

        record, run_dir = self._opened(), self.dir
        tpath = ck.run_file(run_dir, integrity.TASK_FILE)
        epath = ck.run_file(run_dir, integrity.ENV_FILE)
        if not tpath.is_file() or not epath.is_file():
            raise CheckpointError(
                f"{run_dir}: task.yaml or env.yaml is missing; the run directory is damaged"
            )
        try:  # the env file alone first: parsing it imports nothing
            env = load_env_file(epath)
        except DirlError as e:
            raise CheckpointError(f"{run_dir}: the saved env.yaml does not load: {e}") from None
        integrity.require_trust(env, epath, trust_code)
        worldfiles.require_inside(env, run_dir, trust_code, epath)  # before any file is opened
        integrity.check_hashes(run_dir, record)
        try:
            task = load_task(tpath, saved=True)
        except DirlError as e:
            raise CheckpointError(f"{run_dir}: the saved task does not load: {e}") from None
        name = recorded_name(epath.read_text(encoding="utf-8"), record.env, task.env.name)
        if name != task.env.name:  # a run whose env.yaml was copied without its name
            task = dataclasses.replace(task, env=dataclasses.replace(task.env, name=name))
        integrity.check_task_matches(run_dir, record, task)
        worldfiles.check_unchanged(record.world_files, task.env, epath)
        from dirl_cli.graph.legs import without_legs
        from dirl_cli.task.legs import LEG_METHODS

        # a method that splits edges into legs saves them in its graph (DiRL.verify checks
        # them); any other method's graph is the spec's, exactly
        graph = without_legs(record.graph) if record.method in LEG_METHODS else record.graph
        if graph != task_graph(task).to_json():
            raise CheckpointError(
                f"{run_dir}: the manifest's graph does not match its task.yaml; the run is damaged"
            )
        if record.start_mode == "replay" and getattr(task.env, "state", None) not in (
            None,
            "replay",
        ):
            # trained in replay mode (its states are replay rows): reopened in replay mode,
            # even where this dirl could restore the env's states (MuJoCo physics, say)
            task = dataclasses.replace(task, env=dataclasses.replace(task.env, state="replay"))
        return task

    def folders(self, method: str | None = None) -> tuple[str, ...]:
        """The folders the run's method (or ``method``) writes (its registry entry)."""
        from dirl_cli.core.registry import method_entry

        return method_entry(method or self._opened().method).folders

    def check_paths(self) -> None:
        """Refuse a run whose files or its method's folders lead out of it (a symlink)."""
        layout.check_paths(self.dir, self.folders())

    def check_files(self) -> None:
        """What a resume appends to checks out: no file or folder leads out of the run, and
        ``curve.jsonl`` holds the rows the record counts, each a JSON object."""
        saver = self.saver()
        saver.check_paths()
        saver.check_curve(self._opened().curve_rows)

    def check_path(self, graph: Any) -> None:
        """The recorded path is a path of ``graph`` (the bound task's) to a final vertex."""
        record = self._opened()
        path, keys = record.path or [], record.path_edges or []
        graph_edges = {e.key for e in graph.edges}
        if path and (
            path[0] != graph.initial
            or path[-1] not in graph.finals
            or any(k not in graph_edges for k in keys)
        ):
            raise CheckpointError(
                f"{self.dir}/manifest.json: `path` is not a path of the run's graph to a final "
                "vertex; the run is damaged"
            )

    def verify(self, bound: Any, method: Any) -> Any:
        """Every saved file checks out (the method's folders inside the run, the method's own
        ``verify``); returns the final policy of a complete run (None otherwise). ``method``
        is the run's :class:`~dirl_cli.methods.base.Method` (the caller resolves it)."""
        return integrity.verify_saved(self.dir, self._opened(), bound, method)

    # ------------------------------------------------------------------ writing

    @contextlib.contextmanager
    def lock(self):
        """The run's exclusive lock while training (:func:`~dirl_cli.run.checkpoint.run_lock`)."""
        with ck.run_lock(self.dir):
            yield

    def saver(self, method: str | None = None) -> RunSaver:
        """The writer of the run's files, for the run's method (or ``method``, for a new
        run): only inside that method's folders."""
        return RunSaver(self.dir, self.folders(method))

    # ------------------------------------------------------------------ reading

    def file(self, rel: str | Path) -> Path:
        """``dir/rel``, refused (CheckpointError) when a symlink on the way leads out."""
        return layout.run_path(self.dir, rel)

    @property
    def curve_file(self) -> Path:
        return self.file(layout.CURVE)

    @property
    def task_file(self) -> Path:
        return self.file(layout.TASK)

    @property
    def env_file(self) -> Path:
        return self.file(layout.ENV)

    def last_curve_row(self) -> dict[str, Any] | None:
        """The last row of ``curve.jsonl``; None where there is none, or the file is a
        symlink, larger than 64 MiB or unreadable."""
        from dirl_cli.files import safeio

        path = self.dir / layout.CURVE
        try:
            if path.is_symlink():
                return None
            data = safeio.read_bytes(self.file(layout.CURVE), MAX_CURVE_BYTES)
            lines = data.decode("utf-8").strip().splitlines()
            row = json.loads(lines[-1]) if lines else None
        except (OSError, ValueError, RecursionError, CheckpointError):
            return None
        return row if isinstance(row, dict) else None

    def export_folder(self, fmt: str) -> Path:
        """Where ``dirl export`` writes by default: ``export/<format>/`` in the run."""
        return self.dir / layout.EXPORT / fmt

    def check_output_folder(self, out: Path) -> None:
        """An output folder inside the run (``export/``) must not lead out of it."""
        integrity.check_output_folder(self.dir, out)
