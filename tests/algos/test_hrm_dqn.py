"""HRM's DQN controller: training, saving, `dirl eval`, exact resume, and its update."""

import dataclasses
import json

import numpy as np
import pytest

from dirl_cli.algos.hrm_dqn import DQNController
from dirl_cli.core.errors import CheckpointError, ConfigError
from dirl_cli.lifecycle.evaluate import load_run
from dirl_cli.lifecycle.train import train
from dirl_cli.methods.hrm import HRMConfig, OptionPolicy
from dirl_cli.run.checkpoint import load_tensors
from dirl_cli.task.config import load_task
from tests.conftest import StopAfter, evaluate_run
from tests.methods.test_reward_machine_methods import final_tensors, rm_task

# few enough decisions in 400 steps that the warm-up must be short for updates to happen
DQN = {"controller": "dqn", "dqn_learning_starts": 2, "dqn_target_every": 3, "dqn_batch": 4}


def test_dqn_controller_trains_saves_and_evaluates(tmp_path):
    m = train(rm_task("hrm", **DQN), tmp_path / "run")
    assert m.status == "complete" and m.method_data["controller"] == "dqn"
    rec = m.method_data["policy"]
    assert rec["controller"]["kind"] == "dqn" and rec["controller"]["dims"][1:-1] == [30, 30]
    t = final_tensors(tmp_path / "run")
    assert "controller.dqn" in t and "controller.q" not in t
    res = evaluate_run(tmp_path / "run", 10, seed=1)
    assert res.episodes == 10


def test_dqn_controller_resumes_exactly(tmp_path):
    task = rm_task("hrm", seed=2, **DQN)
    full = train(task, tmp_path / "full")
    with pytest.raises(KeyboardInterrupt):
        train(task, tmp_path / "cut", callback=StopAfter(2))
    saved = json.loads((tmp_path / "cut" / "manifest.json").read_text())
    assert saved["status"] == "interrupted" and "checkpoint" in saved["method_data"]
    ckpt = load_tensors(tmp_path / "cut" / "checkpoint" / "learner.safetensors")
    assert ckpt["dqn.counters"][2] > 0 and len(ckpt["dqn.rb"]) > 0  # it was learning
    assert train(run_dir=tmp_path / "cut", resume=True).status == "complete"
    a, b = final_tensors(tmp_path / "full"), final_tensors(tmp_path / "cut")
    assert a.keys() == b.keys()
    for k in a:
        assert (a[k] == b[k]).all(), k
    assert (
        full.method_data["final_success"]
        == json.loads((tmp_path / "cut" / "manifest.json").read_text())["method_data"][
            "final_success"
        ]
    )


# ------------------------------------------------------------------ the controller alone

VALID = np.array([[True, True, False], [False, False, True], [False, False, False]])


def _controller(**kw):
    cfg = dataclasses.replace(HRMConfig(), **{"dqn_learning_starts": 10**9, **kw})
    return DQNController(2, VALID, cfg, np.random.default_rng(0))


def _fill(c, n, seed=1):
    g = np.random.default_rng(seed)
    for _ in range(n):
        obs, obs2 = g.normal(2.0, 3.0, 2), g.normal(2.0, 3.0, 2)
        u = int(g.integers(0, 2))
        o = int(g.choice(np.flatnonzero(VALID[u])))
        u2 = int(g.integers(0, 3))
        c.add(obs, u, o, float(g.normal(0, 5)), 0.99 ** int(g.integers(1, 9)), obs2, u2, u2 == 2)


@pytest.mark.parametrize("clip", [10.0, 0.05])  # 0.05: every tensor's gradient is clipped
def test_an_update_equals_torch(clip):
    import copy

    import torch

    c = _controller(dqn_grad_clip=clip, dqn_target_every=1000)
    _fill(c, 60)
    c.p_t[:] = c.p + np.random.default_rng(3).normal(0, 0.1, c.p.size).astype(np.float32)
    x, act, ret, x2, boot = (
        torch.tensor(a) for a in c.rb.sample(c.cfg.dqn_batch, copy.deepcopy(c.gen))
    )
    leaves = [(torch.tensor(w[0], requires_grad=True), torch.tensor(b[0], requires_grad=True))
              for w, b in c.net]  # fmt: skip
    target = [(torch.tensor(w[0]), torch.tensor(b[0])) for w, b in c.net_t]
    opt = torch.optim.Adam([t for wb in leaves for t in wb], lr=c.cfg.dqn_lr)

    def mlp(layers, h):
        for i, (w, b) in enumerate(layers):
            h = h @ w.T + b
            h = torch.relu(h) if i < len(layers) - 1 else h
        return h

    valid = torch.tensor(VALID)[x2[:, 2:].argmax(1)]
    q2 = mlp(target, x2).masked_fill(~valid, -torch.inf).max(1).values
    y = ret + torch.where(boot > 0, boot * torch.nan_to_num(q2, neginf=0.0), 0.0)
    q = mlp(leaves, x).gather(1, act[:, :1].long())[:, 0]
    torch.nn.functional.huber_loss(q, y, delta=1.0).backward()
    for t in (t for wb in leaves for t in wb):
        torch.nn.utils.clip_grad_norm_([t], clip)
    opt.step()
    c.update()
    for (w, b), (tw, tb) in zip(c.net, leaves, strict=True):
        np.testing.assert_allclose(w[0], tw.detach().numpy(), rtol=0, atol=1e-6)
        np.testing.assert_allclose(b[0], tb.detach().numpy(), rtol=0, atol=1e-6)


def test_it_learns_a_choice_that_depends_on_the_features():
    c = _controller(dqn_learning_starts=10)
    g = np.random.default_rng(1)
    for _ in range(2000):  # at u = 0, option 0 pays 10 obs[0], option 1 pays 10 (1 - obs[0])
        obs = g.uniform(0, 1, 2)
        o = int(g.integers(0, 2))
        c.add(obs, 0, o, 10 * (obs[0] if o == 0 else 1 - obs[0]), 0.99, obs, 2, True)
    assert c.choose(np.array([[0.1, 0.5], [0.9, 0.5]]), np.array([0, 0])).tolist() == [1, 0]


def test_invalid_options_are_never_chosen():
    c = _controller()
    c.net[-1][1][0, 2] = 1e6  # option 2 (valid only at u = 1) has by far the highest value
    obs = np.random.default_rng(0).normal(size=(50, 2))
    assert set(c.choose(obs, np.zeros(50, dtype=np.int64)).tolist()) <= {0, 1}
    assert set(c.choose(obs, np.ones(50, dtype=np.int64)).tolist()) == {2}


def test_the_target_network_is_copied_every_n_updates():
    c = _controller(dqn_learning_starts=1, dqn_target_every=5)
    before = c.p_t.copy()
    _fill(c, 4)
    assert c.updates == 4 and (c.p_t == before).all() and (c.p != before).any()
    _fill(c, 1, seed=2)
    assert c.updates == 5 and (c.p_t == c.p).all()


def test_state_round_trip_continues_exactly():
    a = _controller(dqn_learning_starts=5)
    _fill(a, 30)
    b = _controller(dqn_learning_starts=5)
    b.load_state({k: v.copy() for k, v in a.state().items()})
    _fill(a, 20, seed=4)
    _fill(b, 20, seed=4)
    for k, v in a.state().items():
        assert (v == b.state()[k]).all(), k


def test_a_bad_controller_name_is_a_located_error(tmp_path):
    task = tmp_path / "task.yaml"
    task.write_text(
        "env: rooms9\nspec: reach(2, 0)\ntrain:\n  method: hrm\n  hrm: {controller: dq}\n"
    )
    with pytest.raises(
        ConfigError, match=r"task.yaml:5:21: `controller` must be one of tabular, dqn, got .dq."
    ):
        load_task(task)


class _Stepper:
    """A two-state machine: u = 0 until the first feature exceeds 5, then 1 (done at 2)."""

    def reset(self, obs):
        return np.zeros(len(obs), dtype=np.int64)

    def step(self, u, obs):
        return np.where(obs[:, 0] > 5, 1, u), None

    def done(self, u):
        return u == 2


class _Actor:
    def act(self, x):
        return np.zeros((len(x), 1))


def test_the_policy_chooses_from_the_observation_where_the_state_changes():
    seen = []

    def choose(obs, u):
        seen.append((obs.copy(), u.copy()))
        return np.where(u == 0, 0, 1)

    p = OptionPolicy(_Actor(), _Stepper(), [(0, 1), (1, 2)], choose)
    p.reset(np.array([[0.0, 1.0], [1.0, 2.0]]))
    assert p.o.tolist() == [0, 0] and seen[0][0].tolist() == [[0.0, 1.0], [1.0, 2.0]]
    p.observe(np.array([[6.0, 3.0], [2.0, 4.0]]), np.array([True, True]))
    assert p.o.tolist() == [1, 0] and p.progress.tolist() == [1, 0]
    assert seen[1][0].tolist() == [[6.0, 3.0]] and seen[1][1].tolist() == [1]


@pytest.mark.parametrize(
    "controller", [{"kind": "dqn", "dims": [13, 30, 30, 4]}, {"kind": "dqn"}, {"kind": "mlp"}]
)
def test_a_controller_record_that_does_not_fit_is_refused(controller, tmp_path):
    train(rm_task("hrm", **DQN), tmp_path / "run")
    path = tmp_path / "run" / "manifest.json"
    saved = json.loads(path.read_text())
    saved["method_data"]["policy"]["controller"] = controller
    path.write_text(json.dumps(saved))
    with pytest.raises(CheckpointError, match="the saved controller does not fit the task"):
        load_run(tmp_path / "run")


def test_the_controller_setting_is_checked_on_a_config_built_in_python():
    from dirl_cli.files.dataclass_yaml import field_problems as problems

    assert problems(HRMConfig(controller="dqn")) == []
    assert problems(HRMConfig(controller="table")) == [
        ("controller", "`controller` must be one of tabular, dqn, got 'table'")
    ]
