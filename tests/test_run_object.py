"""The Run object (``dirl_cli/run/run.py``): a new run refuses to clobber; a saved run opens
with its checked record and task; a missing, tampered or hostile run gives the one-line
located errors every run command gives; a round trip save -> open keeps every byte."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from dirl_cli.core.errors import CheckpointError, DirlError, UntrustedCodeError
from dirl_cli.core.registry import method as get_method
from dirl_cli.lifecycle.train import train
from dirl_cli.run.callbacks import RunFiles
from dirl_cli.run.run import Run
from dirl_cli.task.bind import bind_task
from dirl_cli.task.config import load_task
from tests.conftest import write_task


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> Path:
    """A complete tiny DiRL run."""
    base = tmp_path_factory.mktemp("run")
    task = write_task(
        base / "tiny.yaml",
        {"episodes_per_edge": 1500, "estimate_episodes": 30},
        spec="reach(1, 0)",
        evaluate={"episodes": 10, "horizon": 40},
    )
    m = train(load_task(task), base / "run")
    assert m.complete
    return base / "run"


@pytest.fixture
def copy(saved, tmp_path) -> Path:
    d = tmp_path / "run"
    shutil.copytree(saved, d, symlinks=True)
    return d


# ------------------------------------------------------------------ a new run


def test_new_refuses_a_run_a_file_and_a_folder_that_is_not_empty(saved, tmp_path):
    with pytest.raises(DirlError, match=r"already holds a run; use `--resume"):
        Run.new(saved)
    (tmp_path / "f").write_text("x")
    with pytest.raises(DirlError, match="--out must be a directory, and this is a file"):
        Run.new(tmp_path / "f")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "notes.txt").write_text("mine")
    with pytest.raises(DirlError, match=r"not empty and not a run \(it holds 'notes.txt'\)"):
        Run.new(tmp_path / "full")
    leftovers = tmp_path / "killed"  # a first start killed before its record: accepted
    leftovers.mkdir()
    for name in ("lock", "task.yaml", ".env.abc123.tmp"):
        (leftovers / name).write_text("")
    Run.new(leftovers)


def test_make_and_discard_remove_only_a_folder_they_made(tmp_path):
    run = Run.new(tmp_path / "a" / "b")
    run.make()
    assert run.created and run.dir.is_dir()
    (run.dir / "lock").write_text("")
    run.discard()
    assert not run.dir.exists()
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "lock").write_text("")
    kept = Run.new(tmp_path / "mine")
    kept.make()
    kept.discard()  # not made here: kept
    assert (tmp_path / "mine" / "lock").exists()


def test_start_save_open_round_trip(tmp_path):
    """What a new run writes through its saver opens again as the same record, task and
    files (the record's JSON byte for byte)."""
    task = load_task(
        write_task(tmp_path / "t.yaml", {"episodes_per_edge": 100}, spec="reach(1, 0)")
    )
    run = Run.new(tmp_path / "run")
    run.make()
    bound = bind_task(task)
    saver = run.saver(task.train.method)
    record = run.start(task, bound.graph, saver)
    bound.close()
    files = RunFiles(arrays={"states/0-1.npy": __import__("numpy").zeros((2, 2))})
    saver.on_files(files)
    saver.on_curve({"env_steps": 1, "success": 0.5, "episodes": 2, "ci95": [0, 1], "wall_s": 0})
    saver.on_checkpoint(record)
    opened = Run.open(tmp_path / "run")
    assert opened.record.to_json() == record.to_json()
    assert json.loads((run.dir / "manifest.json").read_text()) == record.to_json()
    assert opened.task().spec_text == task.spec_text
    assert opened.task().train == task.train
    assert opened.last_curve_row()["success"] == 0.5
    assert opened.state() == "interrupted"  # recorded running, nobody holds the lock
    opened.check_files()
    assert files.sha256["states/0-1.npy"]


def test_open_a_saved_run_reads_and_verifies_it(saved):
    run = Run.open(saved)
    assert run.complete and run.state() == "complete"
    task = run.task()
    bound = bind_task(task)
    try:
        run.check_path(bound.graph)
        policy = run.verify(bound, get_method(run.record.method))
    finally:
        bound.close()
    assert policy is not None
    assert run.last_curve_row() is not None
    assert run.file("task.yaml") == run.task_file == saved / "task.yaml"


# ------------------------------------------------------------------ missing, tampered, hostile


def test_open_a_missing_or_foreign_folder(tmp_path):
    with pytest.raises(CheckpointError, match=r"^\S+/nope: no such run directory$"):
        Run.open(tmp_path / "nope")
    (tmp_path / "file").write_text("")
    with pytest.raises(CheckpointError, match="not a directory; pass the run directory"):
        Run.open(tmp_path / "file")
    (tmp_path / "empty").mkdir()
    with pytest.raises(CheckpointError, match=r"manifest.json: missing; .* not a dirl run"):
        Run.open(tmp_path / "empty")


def test_open_a_damaged_record(copy):
    (copy / "manifest.json").write_text('{"format": "dirl-run/1", "spec": 3}')
    with pytest.raises(CheckpointError, match="manifest lacks `graph`"):
        Run.open(copy)


def test_a_tampered_task_file_is_refused(copy):
    (copy / "task.yaml").write_text((copy / "task.yaml").read_text() + "\n# edited\n")
    run = Run.open(copy)
    with pytest.raises(CheckpointError, match=r"task.yaml: changed since training"):
        run.task()


def test_a_missing_task_file_is_refused(copy):
    (copy / "env.yaml").unlink()
    with pytest.raises(CheckpointError, match=r"task\.yaml or env\.yaml is missing"):
        Run.open(copy).task()


def test_a_hostile_env_imports_nothing_without_trust(copy, tmp_path):
    marker = tmp_path / "MARKER"
    (copy / "env.yaml").write_text(
        "kind: gymnasium\nenv_id: os:system\n"
        f"kwargs: {{command: touch {marker}}}\npredicates: dirl_cli.envs.rooms.predicates\n"
    )
    with pytest.raises(UntrustedCodeError, match=r"imports module `os` and calls `system`"):
        Run.open(copy).task()
    with pytest.raises(CheckpointError, match=r"env.yaml: changed since training"):
        Run.open(copy).task(trust_code=True)
    assert not marker.exists()


def test_a_folder_linked_out_of_the_run_is_refused(copy, tmp_path):
    outside = tmp_path / "elsewhere"
    shutil.move(copy / "edges", outside)
    os.symlink(outside, copy / "edges")
    run = Run.open(copy)
    with pytest.raises(CheckpointError, match="leads out of the run directory"):
        run.check_paths()
    with pytest.raises(CheckpointError, match="leads out of the run directory"):
        run.check_files()


def test_a_damaged_curve_is_refused_for_a_resume(copy):
    (copy / "curve.jsonl").write_text('{"env_steps": 1}\n[1, 2\n')
    run = Run.open(copy)
    with pytest.raises(CheckpointError, match=r"curve.jsonl:2: not a learning-curve row"):
        run.check_files()
    assert run.last_curve_row() is None
    m = json.loads((copy / "manifest.json").read_text())
    m["curve_rows"] = 5
    (copy / "manifest.json").write_text(json.dumps(m))
    (copy / "curve.jsonl").write_text('{"env_steps": 1}\n')
    with pytest.raises(CheckpointError, match=r"1 learning-curve rows, .* \(rows were lost\)"):
        Run.open(copy).check_files()
