"""HRM's DQN controller: training, saving, `dirl eval`, exact resume, and its update."""

import dataclasses
import json

import numpy as np
import pytest

from dirl_cli.bind import bind_task
from dirl_cli.config import load_task
from dirl_cli.errors import ConfigError
from dirl_cli.evaluate import evaluate, load_run
from dirl_cli.methods.hrm import HRMConfig, _HRMLearner
from dirl_cli.methods.hrm_dqn import DQNController
from dirl_cli.train import train
from tests.methods.test_reward_machine_methods import _StopAt, final_tensors, tiny_task

# few enough decisions in 400 steps that the warm-up must be short for updates to happen
DQN = {"controller": "dqn", "dqn_learning_starts": 2, "dqn_target_every": 3, "dqn_batch": 4}


def test_dqn_controller_trains_saves_and_evaluates(tmp_path):
    m = train(tiny_task("hrm", **DQN), tmp_path / "run")
    assert m.status == "complete" and m.method_data["controller"] == "dqn"
    rec = m.method_data["policy"]
    assert rec["controller"]["kind"] == "dqn" and rec["controller"]["dims"][1:-1] == [30, 30]
    t = final_tensors(tmp_path / "run")
    assert "controller.dqn" in t and "controller.q" not in t
    run = load_run(tmp_path / "run")
    try:
        res = evaluate(run, 10, seed=1)
    finally:
        run.close()
    assert res.episodes == 10


def test_dqn_controller_resumes_exactly(tmp_path):
    task = tiny_task("hrm", seed=2, **DQN)
    full = train(task, tmp_path / "full")
    with pytest.raises(KeyboardInterrupt):
        train(task, tmp_path / "cut", callback=_StopAt(2))
    saved = json.loads((tmp_path / "cut" / "manifest.json").read_text())
    assert saved["status"] == "interrupted" and "checkpoint" in saved["method_data"]
    assert train(run_dir=tmp_path / "cut", resume=True).status == "complete"
    a, b = final_tensors(tmp_path / "full"), final_tensors(tmp_path / "cut")
    assert a.keys() == b.keys()
    for k in a:
        assert (a[k] == b[k]).all(), k
    assert full.method_data["final_success"] == json.loads(
        (tmp_path / "cut" / "manifest.json").read_text()
    )["method_data"]["final_success"]
