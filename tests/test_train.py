"""End to end on a small 9-rooms task: train, eval, interrupt + resume, damaged runs."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from dirl_cli.core.errors import CheckpointError
from dirl_cli.lifecycle.evaluate import load_run
from dirl_cli.lifecycle.train import train
from dirl_cli.task.config import load_task
from tests.conftest import StopAfter, TrainedEdges, dirl, evaluate_run

ROOT = Path(__file__).resolve().parents[1]
TASK = f"""env: {ROOT / "envs" / "rooms9.yaml"}
spec: (reach(1, 0) or reach(0, 1)); reach(0, 0)
train:
  episodes_per_edge: 3000
  estimate_episodes: 200
eval:
  episodes: 300
  horizon: 60
seed: 3
"""


@pytest.fixture(scope="module")
def task_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("task") / "small.yaml"
    p.write_text(TASK)
    return p


@pytest.fixture(scope="module")
def full_run(task_file, tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("runs") / "full"
    manifest = train(load_task(task_file), run_dir)
    return run_dir, manifest


def test_train_writes_an_inspectable_run(full_run):
    run_dir, m = full_run
    assert m.status == "complete" and m.path[0] == 0
    data = json.loads((run_dir / "manifest.json").read_text())
    assert data["spec"].startswith("(reach(1, 0) or reach(0, 1))")
    for key in m.path_edges:
        rec = data["edges"][key]
        assert (run_dir / rec["weights"]).is_file() and (run_dir / rec["states"]).is_file()
        assert 0 <= rec["ci95"][0] <= rec["estimate"] <= rec["ci95"][1] <= 1
        assert (
            rec["episodes"] == 200
            and rec["env_steps"] == rec["train_env_steps"] + rec["estimate_env_steps"]
        )
        assert (run_dir / rec["log"]).read_text().count("\n") == rec["iterations"] >= 1
    assert data["total_env_steps"] == sum(r["env_steps"] for r in data["edges"].values())
    assert set(data["config"]["train"]) >= {
        "algo",
        "episodes_per_edge",
        "steps_per_edge",
        "estimate_episodes",
        "ars",
    }


def test_eval_success_floor(full_run):
    run_dir, _ = full_run
    res = evaluate_run(run_dir, 300, seed=0)
    assert res.rate >= 0.8, res.rate
    r = dirl("eval", run_dir, "--json", "--episodes", "200")
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert set(data) >= {"success_rate", "ci95", "episodes", "train_env_steps"}
    assert data["episodes"] == 200 and data["ci95"][0] <= data["success_rate"] <= data["ci95"][1]


def test_interrupt_then_resume_equals_uninterrupted(full_run, task_file, tmp_path):
    _full_dir, full = full_run
    run_dir = tmp_path / "cut"
    with pytest.raises(KeyboardInterrupt):
        train(load_task(task_file), run_dir, callback=StopAfter(1, "on_edge_end"))
    cut = json.loads((run_dir / "manifest.json").read_text())
    assert cut["status"] == "interrupted" and len(cut["edges"]) == 1
    trained = TrainedEdges()
    resumed = train(run_dir=run_dir, resume=True, callback=trained)
    assert next(iter(cut["edges"])) not in trained.keys  # the saved edge was not retrained
    assert resumed.path == full.path
    for key, rec in full.edges.items():
        assert resumed.edges[key].weights_sha256 == rec.weights_sha256, key
        assert resumed.edges[key].estimate == rec.estimate
    assert resumed.total_env_steps == full.total_env_steps


def test_damaged_runs_give_clear_errors(full_run, tmp_path):
    import shutil

    src, m = full_run
    key = m.path_edges[0]

    def copy(name):
        d = tmp_path / name
        shutil.copytree(src, d)
        return d

    d = copy("truncated")
    text = (d / "manifest.json").read_text()
    (d / "manifest.json").write_text(text[: len(text) // 2])
    with pytest.raises(CheckpointError, match="corrupted manifest"):
        load_run(d)
    r = dirl("eval", d)
    assert r.returncode == 1 and "corrupted manifest" in r.stderr and "Traceback" not in r.stderr

    d = copy("weights")
    (d / "edges" / f"{key}.safetensors").write_bytes(b"not a weights file")
    with pytest.raises(CheckpointError, match="not a safetensors file"):  # its header, first
        load_run(d)

    d = copy("missing")
    (d / "edges" / f"{key}.safetensors").unlink()
    r = dirl("eval", d)
    assert r.returncode == 1 and "missing edge weights" in r.stderr

    r = dirl("eval", tmp_path / "nowhere")
    assert r.returncode == 1 and "no such run directory" in r.stderr
    r = dirl("eval", ROOT / "specs")
    assert r.returncode == 1 and "not a dirl run directory" in r.stderr


def test_a_second_trainer_on_the_same_run_is_refused(full_run, tmp_path):
    import fcntl
    import os
    import shutil

    from dirl_cli.run.checkpoint import lock_holder, run_lock

    src, _ = full_run
    d = tmp_path / "locked"
    shutil.copytree(src, d)
    m = json.loads((d / "manifest.json").read_text())
    m.update(status="interrupted", path=None, path_edges=None)
    (d / "manifest.json").write_text(json.dumps(m))
    with run_lock(d):  # a live trainer holds the lock (another open file: flock conflicts)
        assert lock_holder(d) == os.getpid()
        with pytest.raises(CheckpointError, match=f"another `dirl train` \\(pid {os.getpid()}\\)"):
            train(run_dir=d, resume=True)
    assert lock_holder(d) is None  # released with its file descriptor
    (d / "lock").write_text("999999999\n")  # what a dead trainer leaves: nobody holds it
    assert train(run_dir=d, resume=True).status == "complete"
    fd = os.open(d / "lock", os.O_RDONLY)
    try:  # free again after the run
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    finally:
        os.close(fd)


# One edge that ARS trains for its whole budget (no early stop): ~1.3 M env steps, seconds
# of work even at today's speed (at 20000 episodes a run could end within the 0.3 s the
# test waits), so the signal always arrives while it trains.
LONG_TASK = f"""env: {ROOT / "envs" / "rooms9.yaml"}
spec: reach(0, 1)
train:
  episodes_per_edge: 60000
  estimate_episodes: 200
  ars: {{stop_success: null}}
"""


def test_sigterm_saves_like_ctrl_c(tmp_path):
    import signal
    import time

    task_file = tmp_path / "long.yaml"
    task_file.write_text(LONG_TASK)
    run_dir = tmp_path / "term"
    p = subprocess.Popen(
        [sys.executable, "-m", "dirl_cli", "train", str(task_file), "--out", str(run_dir)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    deadline = time.time() + 60
    while time.time() < deadline and not (run_dir / "manifest.json").exists():
        time.sleep(0.05)
    time.sleep(0.3)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    m = json.loads((run_dir / "manifest.json").read_text())
    assert p.returncode == 130 and "--resume" in err and m["status"] == "interrupted"
    from dirl_cli.run.checkpoint import lock_holder

    assert lock_holder(run_dir) is None
    assert train(run_dir=run_dir, resume=True).status == "complete"


@pytest.mark.parametrize(
    "mutate, words",
    [
        (lambda m: m.__setitem__("path_edges", list(reversed(m["path_edges"]))), "does not follow"),
        (lambda m: m.__setitem__("path", "abc"), "list of vertex ids"),
        (lambda m: m.__setitem__("edges", []), "mapping of edge records"),
        (lambda m: next(iter(m["edges"].values())).__setitem__("weights", 5), "wrong type"),
        (lambda m: next(iter(m["edges"].values())).__setitem__("estimate", 1.5), "out of range"),
        (
            lambda m: next(iter(m["edges"].values())).__setitem__("states", "../../x.npy"),
            "inside the run",
        ),
    ],
)
def test_hand_edited_manifests_are_refused(full_run, tmp_path, mutate, words):
    import shutil

    src, _ = full_run
    d = tmp_path / "edited"
    shutil.copytree(src, d)
    m = json.loads((d / "manifest.json").read_text())
    mutate(m)
    (d / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(CheckpointError, match=words):
        load_run(d)
    with pytest.raises(CheckpointError, match=words):
        train(run_dir=d, resume=True)
