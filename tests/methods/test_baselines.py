"""SPECTRL and TLTL on rooms: step counting, soundness of the scores, learning phi2, driver."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from dirl_cli.algos.rollout_ars import (
    HeadMLP,
    ProductPolicy,
    RolloutARSConfig,
    judge,
    learn_rollouts,
    run_policy,
)
from dirl_cli.files.dataclass_yaml import field_problems as problems
from dirl_cli.lifecycle.train import bind_task
from dirl_cli.methods import spectrl, tltl
from dirl_cli.methods.rollout_method import horizon_of
from dirl_cli.methods.spectrl import SpectrlConfig
from dirl_cli.task.config import load_task

ROOT = Path(__file__).resolve().parents[2]


def bound_of(name: str):
    return bind_task(load_task(ROOT / "specs" / "rooms9" / f"{name}.yaml"))


class CountingSim:
    """Wraps a simulator and counts every row stepped."""

    def __init__(self, sim):
        self.sim, self.steps = sim, 0
        self.obs_dim, self.act_dim = sim.obs_dim, sim.act_dim
        self.act_low, self.act_high = sim.act_low, sim.act_high

    def initial_states(self, n, rng):
        return self.sim.initial_states(n, rng)

    def reset(self, states):
        return self.sim.reset(states)

    def step(self, actions):
        self.steps += len(actions)
        return self.sim.step(actions)


def make(method: str, name: str, sim=None):
    b = bound_of(name)
    h = horizon_of(SpectrlConfig(), b)
    sim = sim or b.sim
    if method == "spectrl":
        return spectrl.SpectrlTask(b.task.spec, b.fns, sim, h, bound=10.0), spectrl.default_config()
    return tltl.TltlTask(b.task.spec, b.fns, sim, h), tltl.default_config()


def test_horizons_follow_the_reference_rule():
    got = [horizon_of(SpectrlConfig(), bound_of(f"phi{i}")) for i in (1, 2, 3, 4, 5)]
    assert got == [50, 50, 70, 50, 70]  # H = 20 d + c, the reference code's rule (phi1: c = 10)


@pytest.mark.parametrize("method", ["spectrl", "tltl"])
def test_every_simulated_step_is_counted(method):
    sim = CountingSim(bound_of("phi2").sim)
    task, cfg = make(method, "phi2", sim)
    cfg = replace(cfg, iterations=5, directions=4, top=2, eval_every=2, eval_episodes=7)
    res = learn_rollouts(task, cfg, np.random.default_rng(0))
    assert res.env_steps == sim.steps == 5 * 8 * 50 + 3 * 7 * 50  # evals at 2, 4 and the last
    assert [p["iteration"] for p in res.curve] == [2, 4, 5]
    assert [p["env_steps"] for p in res.curve] == [2 * 400 + 350, 4 * 400 + 700, 5 * 400 + 1050]


@pytest.mark.parametrize(("method", "iterations"), [("spectrl", 10), ("tltl", 60)])
def test_a_positive_score_means_the_spec_is_satisfied(method, iterations):
    """SPECTRL: the monitor run accepted (it read s_H too); TLTL: robustness > 0. Either
    implies the Boolean monitor accepts the trajectory. A briefly trained policy on phi2
    (achieve only, so every score is the whole trajectory's) gives both verdicts."""
    task, cfg = make(method, "phi2")
    cfg = replace(cfg, iterations=iterations, eval_episodes=1, eval_every=1000)
    rng = np.random.default_rng([0, 11])  # measured: 25% (spectrl), 56% (tltl) succeed
    policy = learn_rollouts(task, cfg, rng).policy
    traj, scores = run_policy(policy, 300, task.horizon, rng)
    ok = judge(task.spec, task.fns, traj)
    assert 0 < (scores > 0).sum() and not ok.all()  # both verdicts occur
    assert ((scores > 0) <= ok).all()
    if method == "tltl":  # achieve-only: the robustness sign is exactly the Boolean verdict
        np.testing.assert_array_equal(scores > 0, ok)


def test_head_mlp_rows_use_their_own_network():
    rng = np.random.default_rng(0)
    ws = [rng.normal(size=(3, 4, 5)), rng.normal(size=(3, 5, 2))]
    bs = [rng.normal(size=(3, 5)), rng.normal(size=(3, 2))]
    net = HeadMLP(ws, bs, np.zeros(4), np.ones(4), -np.ones(1), np.ones(1))
    x, head = rng.normal(size=(6, 4)), np.array([0, 1, 2, 2, 1, 0])
    a, e = net.forward(x, head)
    for i in range(6):
        h = np.maximum(x[i] @ ws[0][head[i]] + bs[0][head[i]], 0) @ ws[1][head[i]] + bs[1][head[i]]
        assert a[i, 0] == pytest.approx(np.tanh(h[0]))
        assert e[i, 0] == pytest.approx(np.tanh(h[1]))
    arrays, arch = net.to_arrays()
    assert arch == {"kind": "head_mlp", "heads": 3, "dims": [4, 5, 2]}
    assert arrays["layers.1.weight"].shape == (3, 5, 2)


def test_policy_must_be_reset():
    task, cfg = make("spectrl", "phi2")
    res = learn_rollouts(
        task, replace(cfg, iterations=1, directions=2, top=1), np.random.default_rng(0)
    )
    with pytest.raises(RuntimeError):
        ProductPolicy(res.policy.net, task).act(np.zeros((1, 2)))


def test_config_problems():
    bad = RolloutARSConfig(iterations=0, top=40, noise=0.0, hidden=(), stop_success=1.5)
    assert {f for f, _ in problems(bad)} == {
        "iterations",
        "top",
        "noise",
        "hidden",
        "stop_success",
    }
    assert problems(RolloutARSConfig()) == []
    task, _ = make("tltl", "phi2")
    with pytest.raises(ValueError, match="cannot exceed"):
        learn_rollouts(task, RolloutARSConfig(top=40), np.random.default_rng(0))


def test_spectrl_learns_phi2_quickly():
    """Measured: 20 iterations (70 000 steps) reach 100/100 on seed 0; 60 are a margin."""
    task, cfg = make("spectrl", "phi2")
    cfg = replace(cfg, iterations=60, stop_success=0.95)
    res = learn_rollouts(task, cfg, np.random.default_rng([0, 11]))
    traj, _ = run_policy(res.policy, 300, task.horizon, np.random.default_rng(5))
    assert judge(task.spec, task.fns, traj).mean() >= 0.7


@pytest.mark.slow
def test_tltl_learns_phi2():
    task, cfg = make("tltl", "phi2")
    cfg = replace(cfg, iterations=400, stop_success=0.95)
    res = learn_rollouts(task, cfg, np.random.default_rng([0, 11]))
    traj, _ = run_policy(res.policy, 300, task.horizon, np.random.default_rng(5))
    assert judge(task.spec, task.fns, traj).mean() >= 0.7


def test_tltl_policy_is_an_mlp_policy():
    task, cfg = make("tltl", "phi2")
    res = learn_rollouts(task, replace(cfg, iterations=3), np.random.default_rng(0))
    obs = np.random.default_rng(1).uniform(0, 8, size=(10, 2))
    res.policy.reset(obs)
    np.testing.assert_allclose(res.policy.net.network(0).act(obs), res.policy.act(obs))
