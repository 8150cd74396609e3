"""`dirl train --workers N`: sibling edges in worker processes give the very same run."""

import hashlib
import subprocess
import sys
from pathlib import Path

import pytest

from dirl_cli.core.registry import METHODS
from dirl_cli.lifecycle.train import override, train
from dirl_cli.task.config import load_task

ROOT = Path(__file__).resolve().parents[1]


def _digest(run_dir: Path, manifest) -> dict:
    out = {}
    for key, rec in manifest.edges.items():
        files = [rec.weights, rec.states]
        out[key] = (
            rec.estimate,
            rec.successes,
            rec.env_steps,
            rec.start_path,
            [hashlib.sha256((run_dir / f).read_bytes()).hexdigest() for f in files],
        )
    return out


def test_two_workers_give_the_same_path_estimates_and_files(tmp_path):
    # rooms16-blocked phi3 at 10000 episodes per edge: 6 edges, siblings at u0 and u3
    task = override(load_task(ROOT / "specs/rooms16-blocked/phi3.yaml"), episodes_per_edge=10000)
    one = train(task, tmp_path / "w1", workers=1)
    two = train(task, tmp_path / "w2", workers=2)
    assert one.complete and two.complete
    assert two.path == one.path and two.path_edges == one.path_edges
    assert list(two.edges) == list(one.edges)  # same edges trained, recorded in the same order
    assert _digest(tmp_path / "w2", two) == _digest(tmp_path / "w1", one)
    assert two.total_env_steps == one.total_env_steps
    assert two.processed == one.processed
    assert two.path_lower_bound == one.path_lower_bound


def test_workers_must_be_positive(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "dirl_cli", "train", "specs/rooms9/phi1.yaml", "--workers", "0",
         "--out", str(tmp_path / "r")],
        capture_output=True, text=True, cwd=ROOT, timeout=120,
    )  # fmt: skip
    assert r.returncode == 1 and "--workers must be at least 1" in r.stderr  # a usage error
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize("method", sorted(METHODS))
def test_workers_is_dirls_alone_and_a_note_for_every_other_method(method, tmp_path, capsys):
    """Only a method that trains sibling edges uses --workers; every other one says so in
    one line (on a new run and on --resume) and trains as with --workers 1."""
    from tests.conftest import cli
    from tests.methods.test_conformance import task_text

    task_file = tmp_path / "task.yaml"
    task_file.write_text(task_text("rooms", method))
    run = tmp_path / "run"
    code, _out, err = cli(capsys, "train", task_file, "--out", run, "--workers", "2", "-q")
    said = 0 if METHODS[method].parallel_edges else 1
    assert code == 0 and err.count("--workers is not used") == said, err
    code, _out, err = cli(capsys, "train", "--resume", run, "--workers", "2", "-q")
    assert code == 0 and err.count("--workers is not used") == said, err
