"""QRM, CRM and HRM on 9-rooms phi2 with tiny budgets: train, curve, eval, exact resume."""

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dirl_cli.lifecycle.train import override, train
from dirl_cli.methods.hrm import HRMConfig, _HRMLearner, machine_options
from dirl_cli.methods.product import RMConfig, episode_horizon, task_machine
from dirl_cli.methods.reward_machines import MachinePolicy
from dirl_cli.task.bind import bind_task
from dirl_cli.task.config import load_task
from tests.conftest import StopAfter, evaluate_run, tiny_task, write_task

ROOT = Path(__file__).resolve().parents[2]
PHI2 = ROOT / "specs" / "rooms9" / "phi2.yaml"
TINY = {
    "env_steps": 400,
    "learning_starts": 100,
    "eval_every": 150,
    "eval_episodes": 5,
    "train_every": 50,
    "gradient_steps": 5,
}


def rm_task(method: str, seed: int = 0, **more):
    return tiny_task(method, {**TINY, **more}, seed)


def final_tensors(run_dir: Path):
    from dirl_cli.run.checkpoint import load_tensors

    return load_tensors(run_dir / "policy" / "final.safetensors")


NEXT_ROOM = {  # enough to learn the next room up (measured, seed 0: 50/50 for all three)
    "env_steps": 4000,
    "eval_every": 1000,
    "eval_episodes": 50,
    "learning_starts": 300,
    "train_every": 50,
    "gradient_steps": 25,
}


@pytest.mark.parametrize("method", ["qrm", "crm", "hrm"])
def test_learns_the_next_room_saves_and_evaluates(method, tmp_path):
    """`reach(1, 0)` in 4000 env steps: the last curve point and a fresh `dirl eval` of 50
    rollouts both succeed every time (measured: QRM, CRM and HRM 50/50 at seed 0; at 3000
    steps QRM and CRM reach only 25/50)."""
    tf = write_task(
        tmp_path / "next.yaml", {}, spec="reach(1, 0)", evaluate={"episodes": 50, "horizon": 40}
    )
    m = train(tiny_task(method, NEXT_ROOM, task_file=tf), tmp_path / "run")
    assert m.status == "complete" and m.method == method
    assert m.total_env_steps == NEXT_ROOM["env_steps"]  # every simulated step, nothing else
    rows = [json.loads(x) for x in (tmp_path / "run" / "curve.jsonl").read_text().splitlines()]
    assert len(rows) == 4 and rows[-1]["env_steps"] == 4000  # a point per 1000 steps, and the end
    assert all(r["episodes"] == 50 for r in rows) and rows[0]["success"] == 0.0
    assert rows[-1]["success"] == 1.0
    assert "checkpoint" not in m.method_data and m.method_data["policy"]["sha256"]
    res = evaluate_run(tmp_path / "run", 50, seed=1)
    assert (res.episodes, res.successes, res.horizon) == (50, 50, 40)


@pytest.mark.parametrize("method", ["crm", "hrm"])
def test_an_interrupted_run_resumes_exactly(method, tmp_path):
    task = rm_task(method, seed=2)
    train(task, tmp_path / "full")
    with pytest.raises(KeyboardInterrupt):  # after the first checkpoint, at the second point
        train(task, tmp_path / "cut", callback=StopAfter(2))
    saved = json.loads((tmp_path / "cut" / "manifest.json").read_text())
    assert saved["status"] == "interrupted" and "checkpoint" in saved["method_data"]
    m = train(run_dir=tmp_path / "cut", resume=True)
    assert m.status == "complete"
    before = (tmp_path / "cut" / "curve.jsonl").read_text()
    assert train(run_dir=tmp_path / "cut", resume=True).status == "complete"  # nothing to do
    assert (tmp_path / "cut" / "curve.jsonl").read_text() == before
    a, b = final_tensors(tmp_path / "full"), final_tensors(tmp_path / "cut")
    assert a.keys() == b.keys()
    for k in a:
        assert (a[k] == b[k]).all(), k

    def curve(d):
        return [json.loads(x)["success"] for x in (d / "curve.jsonl").read_text().splitlines()]

    assert curve(tmp_path / "full") == curve(tmp_path / "cut")[: len(curve(tmp_path / "full"))]


def test_episode_horizon_is_m_d_plus_c():
    bound = bind_task(load_task(ROOT / "specs" / "rooms9" / "phi5.yaml"))
    machine, _ = task_machine(bound)
    assert episode_horizon(machine, RMConfig()) == 20 * 2 + 30  # 9-rooms phi5: d = 2


def test_machine_policy_keeps_the_machine_state():
    bound = bind_task(load_task(PHI2))
    _, stepper = task_machine(bound)

    class Zero:
        def act(self, x):
            assert x.shape == (2, 2 + len(stepper.live_states))
            return np.zeros((2, 2))

    pol = MachinePolicy(Zero(), stepper, 2)
    pol.reset(np.array([[1.0, 1.0], [1.0, 1.0]]))
    assert not pol.finished.any()
    pol.observe(np.array([[1.0, 1.0], [24.0, 4.0]]), np.array([True, True]))  # (2, 0) centre
    assert pol.finished.tolist() == [False, True] and pol.progress.tolist() == [0, 1]
    assert (pol.act(np.zeros((2, 2))) == 0).all()


def test_hrm_option_rewards():
    task = rm_task("hrm", r_min=-7.0)
    bound = bind_task(task)
    learner = _HRMLearner(bound, task.method_config)
    assert machine_options(learner.stepper) == [(0, 1)]
    obs, a = np.array([[4.0, 4.0]]), np.zeros((1, 2))
    x, _, r, _, term = learner._option_rows(obs, a, np.array([[24.0, 4.0]]))  # reaches (2, 0)
    assert x.shape == (1, 3) and term.tolist() == [True] and r[0] == 1.0 + 1000.0
    _, _, r, _, term = learner._option_rows(obs, a, np.array([[4.0, 5.0]]))
    assert term.tolist() == [False] and r[0] < 0  # the loop: the value of the next target
    bound.close()


def test_hrm_r_min_default_is_the_intended_value():
    assert HRMConfig().r_min == -1000.0 and HRMConfig().r_max == 1000.0


def test_method_flag_takes_the_method_defaults():
    task = override(load_task(PHI2), method="crm")
    assert task.train.method == "crm" and task.method_config == RMConfig()
    assert override(load_task(PHI2), method="hrm").method_config == HRMConfig()


def test_export_refuses_a_machine_policy(tmp_path):
    train(rm_task("qrm"), tmp_path / "run")
    out = subprocess.run(
        [sys.executable, "-m", "dirl_cli", "export", str(tmp_path / "run")],
        capture_output=True, text=True, cwd=ROOT, timeout=300,
    )  # fmt: skip
    assert out.returncode == 1
    assert "keeps the machine's state" in out.stderr and len(out.stderr.strip().splitlines()) == 1


def test_crm_is_qrm_when_the_machine_has_one_live_state(tmp_path):
    # 9-rooms phi2: q0 and the terminal state; the only counterfactual row is the real one
    train(rm_task("qrm"), tmp_path / "q")
    train(rm_task("crm"), tmp_path / "c")
    a, b = final_tensors(tmp_path / "q"), final_tensors(tmp_path / "c")
    assert all((a[k] == b[k]).all() for k in a)


def test_crm_stores_one_row_per_live_state_and_real_step():
    from dirl_cli.methods.reward_machines import _ProductTD3

    task = override(load_task(ROOT / "specs" / "rooms9" / "phi5.yaml"), method="crm")
    task = dataclasses.replace(task, method_config=dataclasses.replace(task.method_config, **TINY))
    bound = bind_task(task)
    crm = _ProductTD3(bound, task.method_config, counterfactual=True)
    qrm = _ProductTD3(bound, task.method_config, counterfactual=False)
    assert crm.m == 3  # phi5's machine: 4 states, one of them terminal
    for learner in (crm, qrm):
        learner.episode(np.random.default_rng(0))
    assert crm.env_steps == qrm.env_steps == crm.horizon == 70
    assert crm.agent.rb.size == 3 * crm.env_steps and qrm.agent.rb.size == qrm.env_steps
    bound.close()


def test_a_checkpoint_of_the_torch_agent_is_refused(tmp_path):
    """Runs interrupted before the numpy TD3Agent hold the torch agent's state (keys like
    ``qf1.0.weight``, ``gen``); resuming one is a one-line CheckpointError naming the file."""
    from dirl_cli.core.errors import CheckpointError
    from dirl_cli.run import checkpoint as ck

    task = rm_task("qrm", seed=2)
    with pytest.raises(KeyboardInterrupt):
        train(task, tmp_path / "cut", callback=StopAfter(2))
    mpath, path = (
        tmp_path / "cut" / "manifest.json",
        tmp_path / "cut" / "checkpoint" / "learner.safetensors",
    )
    old = {
        "qf1.0.weight": np.zeros((30, 9), np.float32),
        "q_opt.0.exp_avg": np.zeros((30, 9), np.float32),
        "gen": np.zeros(5056, np.uint8),
    }
    m = json.loads(mpath.read_text())
    m["method_data"]["checkpoint"]["sha256"] = ck.save_tensors(path, old)
    mpath.write_text(json.dumps(m))
    with pytest.raises(CheckpointError, match=r"learner\.safetensors: .*torch TD3 agent.*again"):
        train(run_dir=tmp_path / "cut", resume=True)
