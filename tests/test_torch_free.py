"""Rooms (ARS) and QRM runs need no torch: weights are safetensors read into numpy; a torch
pickle in their place is refused."""

import hashlib
import json

import pytest

from dirl_cli.core.errors import CheckpointError
from dirl_cli.lifecycle.evaluate import load_run
from dirl_cli.lifecycle.train import override, train
from dirl_cli.task.config import load_task
from tests.conftest import ROOT, dirl, no_torch_env


def test_rooms_train_and_eval_with_torch_unimportable(tmp_path):
    env = no_torch_env(tmp_path)
    run = tmp_path / "run"
    r = dirl(
        "train",
        "specs/rooms9/phi1.yaml",
        "--episodes-per-edge",
        "1200",
        "--out",
        run,
        "-q",
        env=env,
    )
    assert r.returncode == 0, r.stderr
    assert "TORCH-IMPORT-ATTEMPT" not in r.stderr
    assert sorted(p.suffix for p in (run / "edges").iterdir()) == [".safetensors"] * len(
        list((run / "edges").iterdir())
    )
    r = dirl("eval", run, "--episodes", "50", env=env)
    assert r.returncode == 0, r.stderr
    assert "TORCH-IMPORT-ATTEMPT" not in r.stderr and "success" in r.stdout.lower()


def test_ravi_trains_and_evaluates_with_torch_unimportable(tmp_path):
    """R-avi trains its options with numpy ARS: nothing of it needs torch."""
    env = no_torch_env(tmp_path)
    task = tmp_path / "phi2.yaml"  # specs/rooms9/phi2.yaml on a tiny budget
    task.write_text(
        f"env: {ROOT / 'envs/rooms9.yaml'}\nspec: reach(2, 0) or reach(0, 2)\n"
        "train:\n  method: ravi\n  ars: {directions: 4, top: 2}\n"
        "  ravi: {outer_iterations: 1, option_episodes: 150, smdp_rollouts: 5, "
        "sample_rollouts: 10, region_samples: 10, eval_episodes: 5}\n"
    )
    run = tmp_path / "run"
    r = dirl("train", task, "--out", run, "-q", env=env)
    assert r.returncode == 0 and "TORCH-IMPORT-ATTEMPT" not in r.stderr, r.stderr
    r = dirl("eval", run, "--episodes", "5", env=env)
    assert r.returncode == 0 and "TORCH-IMPORT-ATTEMPT" not in r.stderr, r.stderr


def test_torch_pickled_weights_are_refused_in_one_line(tmp_path):
    import torch

    task = override(load_task(ROOT / "specs/rooms9/phi1.yaml"), episodes_per_edge=1200)
    run = tmp_path / "run"
    train(task, run)
    # a weights file that is a torch pickle, not safetensors, with a matching checksum
    mpath = run / "manifest.json"
    m = json.loads(mpath.read_text())
    from safetensors.numpy import load_file

    key, rec = next(iter(m["edges"].items()))
    arrays = load_file(run / rec["weights"])
    (run / rec["weights"]).unlink()
    rec["weights"] = f"edges/{key}.pt"
    torch.save({k: torch.as_tensor(v) for k, v in arrays.items()}, run / rec["weights"])
    rec["weights_sha256"] = hashlib.sha256((run / rec["weights"]).read_bytes()).hexdigest()
    mpath.write_text(json.dumps(m))
    with pytest.raises(CheckpointError, match=r"\.pt: not a readable weights file"):
        load_run(run)


QRM_TINY = """env: rooms9
spec: reach(2, 0) or reach(0, 2)
train:
  method: qrm
  qrm: {env_steps: 400, learning_starts: 100, eval_every: 200, eval_episodes: 5,
        train_every: 50, gradient_steps: 5}
seed: 0
"""


def test_qrm_train_and_eval_with_torch_unimportable(tmp_path):
    """The reward-machine methods' TD3 is numpy: training (checkpoints included) and eval
    of a QRM run never import torch."""
    env = no_torch_env(tmp_path)
    task = tmp_path / "qrm.yaml"
    task.write_text(QRM_TINY)
    run = tmp_path / "run"
    r = dirl("train", task, "--out", run, "-q", env=env)
    assert r.returncode == 0, r.stderr
    assert "TORCH-IMPORT-ATTEMPT" not in r.stderr
    assert json.loads((run / "manifest.json").read_text())["status"] == "complete"
    r = dirl("eval", run, "--episodes", "20", env=env)
    assert r.returncode == 0, r.stderr
    assert "TORCH-IMPORT-ATTEMPT" not in r.stderr and "success" in r.stdout.lower()
