"""Fetch end to end on a tiny budget: TD3 trains, the run is interrupted, resumed (edge 2
starts from MuJoCo states restored from edge 1's stored states) and evaluated."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("gymnasium_robotics")  # the `fetch` extra
pytest.importorskip("mujoco")

from dirl_cli.lifecycle.train import train
from dirl_cli.task.config import load_task
from tests.conftest import StopAfter

ROOT = Path(__file__).resolve().parents[1]
# Tautological targets keep the tiny budget's result certain; the plumbing is real.
TASK = f"""env: {ROOT / "envs" / "fetch.yaml"}
spec: NearObj | !NearObj; LiftedObj | !LiftedObj
train:
  algo: td3
  episodes_per_edge: 4
  steps_per_edge: 5
  estimate_episodes: 8
  td3: {{learning_starts: 10, batch_size: 16, hidden: [16, 16], train_every: 5, gradient_steps: 5}}
eval:
  episodes: 6
  horizon: 20
"""


def test_fetch_train_interrupt_resume_eval(tmp_path):
    task_file = tmp_path / "smoke.yaml"
    task_file.write_text(TASK)
    run_dir = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        train(load_task(task_file), run_dir, callback=StopAfter(1, "on_edge_end"))
    assert json.loads((run_dir / "manifest.json").read_text())["status"] == "interrupted"
    cli = [sys.executable, "-m", "dirl_cli"]
    r = subprocess.run(
        [*cli, "train", "--resume", str(run_dir), "--quiet"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    m = json.loads((run_dir / "manifest.json").read_text())
    assert m["status"] == "complete" and m["path"] == [0, 1, 2]
    assert m["edges"]["1-2"]["start_states"] == 8  # restored from edge 0-1's reached states
    r = subprocess.run(
        [*cli, "eval", str(run_dir), "--json", "--plot", str(tmp_path / "p.png")],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data["episodes"] == 6 and data["success_rate"] == 1.0
    assert (tmp_path / "p.png").stat().st_size > 1000
