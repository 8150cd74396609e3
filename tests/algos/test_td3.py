"""TD3: the paper's defaults, the numpy policy it returns, terminals, and a rooms edge."""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from dirl_cli.algos import td3  # noqa: E402
from dirl_cli.algos.nets import MLPPolicy, init_mlp, to_torch_module  # noqa: E402
from dirl_cli.algos.td3 import TD3Config, actor_to_policy, learn  # noqa: E402
from dirl_cli.envs.edge import EdgeTask, roll_out  # noqa: E402
from dirl_cli.envs.rooms.envdef import RoomsEnvDef  # noqa: E402
from dirl_cli.envs.rooms.predicates import REGISTRY as ROOMS  # noqa: E402
from dirl_cli.envs.rooms.sim import RoomsSim  # noqa: E402

ROOMS2 = RoomsEnvDef(grid=(2, 2))
# small and quick, same algorithm: 1 gradient step per env step as in the paper
SMALL = TD3Config(hidden=(64, 64), batch_size=128, learning_starts=400, n_envs=8,
                  train_every=50, gradient_steps=50)  # fmt: skip


def always(obs: np.ndarray) -> np.ndarray:
    return np.full(len(obs), np.inf)


def rooms_edge(rng: np.random.Generator, target=(1, 0), horizon: int = 20, safe=always) -> EdgeTask:
    sim = RoomsSim(ROOMS2)
    return EdgeTask(
        sim=sim,
        start_states=sim.initial_states(200, rng),
        target=ROOMS.get("reach").bind(target, ROOMS2),
        safe_first=safe,
        safe_second=None,
        horizon=horizon,
        needs_step=False,
    )


def success_rate(task: EdgeTask, policy, n: int, rng: np.random.Generator) -> float:
    wins, tried, _ = roll_out(task, policy, n, rng)
    return wins / tried


def test_defaults_are_the_papers():
    cfg = TD3Config()
    assert (cfg.gamma, cfg.actor_lr, cfg.critic_lr, cfg.tau) == (0.95, 1e-4, 1e-3, 0.005)
    assert (cfg.buffer_size, cfg.batch_size) == (200_000, 256)
    assert (cfg.train_every, cfg.gradient_steps) == (100, 100)
    assert (cfg.exploration_noise, cfg.hidden, cfg.learning_starts) == (0.15, (256, 256), 1000)
    assert (cfg.policy_noise, cfg.noise_clip, cfg.policy_delay) == (0.2, 0.5, 2)


def test_actor_to_policy_is_the_same_function():
    rng = np.random.default_rng(0)
    low, high = np.array([-1.0, 0.0]), np.array([1.0, 3.0])
    actor = to_torch_module(init_mlp(5, 2, (16, 16), low, high, rng))
    with torch.no_grad():
        for p in actor.parameters():
            p.add_(torch.randn(p.shape) * 0.3)
        actor.obs_mean.copy_(torch.arange(5.0))
        actor.obs_std.copy_(torch.full((5,), 2.0))
    pol = actor_to_policy(actor, low, high)
    assert isinstance(pol, MLPPolicy) and pol.hidden == [16, 16]
    x = rng.normal(size=(32, 5)) * 3
    with torch.no_grad():
        ref = actor(torch.as_tensor(x, dtype=torch.float32)).double().numpy()
    np.testing.assert_allclose(pol.act(x), ref, atol=1e-5)
    tensors, arch = pol.to_state()
    np.testing.assert_allclose(MLPPolicy.from_state(tensors, arch).act(x), pol.act(x))


class _Recorder(td3.ReplayBuffer):
    rows: ClassVar[list] = []

    def add(self, obs, act, rew, next_obs, term) -> None:
        _Recorder.rows.append((np.array(next_obs), np.array(term)))
        super().add(obs, act, rew, next_obs, term)


def test_terminal_on_success_or_lost_safety_not_on_truncation(monkeypatch):
    monkeypatch.setattr(td3, "ReplayBuffer", _Recorder)
    cfg = dataclasses.replace(SMALL, learning_starts=10**6)  # random actions only

    _Recorder.rows = []  # far target, 3 steps: every episode is truncated
    task = rooms_edge(np.random.default_rng(0), target=(1, 1), horizon=3)
    learn(task, cfg, np.random.default_rng(1), episodes=16)
    terms = np.concatenate([t for _, t in _Recorder.rows])
    assert len(terms) == 48 and not terms.any()

    _Recorder.rows = []  # safe while s1 < 5.5: random moves leave it sometimes
    task = rooms_edge(
        np.random.default_rng(0), target=(1, 1), horizon=6, safe=lambda o: 5.5 - o[:, 1]
    )
    learn(task, cfg, np.random.default_rng(2), episodes=64)
    nxt = np.concatenate([o for o, _ in _Recorder.rows])
    terms = np.concatenate([t for _, t in _Recorder.rows])
    np.testing.assert_array_equal(terms, nxt[:, 1] >= 5.5)
    assert 0 < terms.sum() < len(terms)

    _Recorder.rows = []  # near target: terminal exactly where it is reached
    task = rooms_edge(np.random.default_rng(0), target=(0, 0), horizon=8)
    task.needs_step = True
    learn(task, cfg, np.random.default_rng(3), episodes=32)
    nxt = np.concatenate([o for o, _ in _Recorder.rows])
    terms = np.concatenate([t for _, t in _Recorder.rows])
    np.testing.assert_array_equal(terms, task.target(nxt) > 0)
    assert terms.any()


def test_seeded_runs_are_identical():
    cfg = dataclasses.replace(SMALL, learning_starts=100, hidden=(16, 16), batch_size=32)
    pols = []
    for _ in range(2):
        task = rooms_edge(np.random.default_rng(0))
        pols.append(learn(task, cfg, np.random.default_rng(7), episodes=24).policy)
    a, b = pols
    for x, y in zip(a.weights + a.biases, b.weights + b.biases, strict=True):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(a.obs_std, b.obs_std)


def test_callback_logs_and_stops():
    seen = []
    res = learn(rooms_edge(np.random.default_rng(0)), SMALL, np.random.default_rng(0),
                callback=lambda info: seen.append(info) or len(seen) < 3, episodes=80)  # fmt: skip
    assert len(seen) == 3 == len(res.log)
    assert [r["iteration"] for r in seen] == [8, 16, 24]
    assert res.env_steps == seen[-1]["env_steps"] > 0


def test_learns_a_rooms_edge():
    """(0, 0) -> reach(1, 0) through the door, 20 steps: about 10 steps at full speed."""
    rng = np.random.default_rng(0)
    task = rooms_edge(rng)
    res = learn(task, SMALL, rng, episodes=160)
    assert res.log[-1]["gradient_steps"] > 1000
    assert success_rate(task, res.policy, 300, np.random.default_rng(1)) >= 0.9


def test_batched_twin_critic_is_two_critics():
    """The fused pair computes what two separately built critics do, from the same init."""
    x = torch.randn(64, 7)
    torch.manual_seed(3)
    twin = td3.TwinCritic(7, (16, 16))
    torch.manual_seed(3)
    pair = [torch.nn.Sequential(torch.nn.Linear(7, 16), torch.nn.ReLU(), torch.nn.Linear(16, 16),
                                torch.nn.ReLU(), torch.nn.Linear(16, 1)) for _ in range(2)]  # fmt: skip
    with torch.no_grad():
        q = twin(x)
        assert q.shape == (2, 64)
        torch.testing.assert_close(q[0], pair[0](x).squeeze(1))
        torch.testing.assert_close(q[1], pair[1](x).squeeze(1))
        torch.testing.assert_close(twin.q1(x), q[0])
    target = twin.copy()
    assert all(not t.requires_grad for t in target.parameters())
    twin.q1(x.requires_grad_()).sum().backward()
    assert all(t.grad is None for t in twin.parameters())  # the actor loss leaves Q alone
    assert x.grad is not None


@pytest.mark.slow
def test_learns_a_rooms_edge_in_bf16():
    rng = np.random.default_rng(0)
    task = rooms_edge(rng)
    res = learn(task, dataclasses.replace(SMALL, bf16=True), rng, episodes=160)
    assert success_rate(task, res.policy, 300, np.random.default_rng(1)) >= 0.9
