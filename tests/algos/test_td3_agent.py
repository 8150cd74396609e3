"""The numpy TD3Agent: gradients and Adam steps equal torch autograd + torch.optim.Adam, the
same seed gives bit-identical runs, and a saved state resumes bit-exactly."""

import numpy as np
import pytest

from dirl_cli.algos.td3 import TD3Config
from dirl_cli.algos.td3_agent import TD3Agent

OBS, ACT, NORM = 8, 2, 5  # 5 features + a 3-wide one-hot, as QRM's product observation
LOW, HIGH = np.array([-1.0, -0.5]), np.array([1.0, 2.0])


def _agent(seed=0, buffer_size=500, **kw):
    cfg = TD3Config(hidden=(30, 30), batch_size=64, buffer_size=buffer_size, **kw)
    return TD3Agent(OBS, ACT, LOW, HIGH, cfg, np.random.default_rng(seed), NORM)


def _fill(agent, n, seed=1):
    r = np.random.default_rng(seed)
    feats = r.normal(3.0, 2.0, size=(n, NORM))
    onehot = np.eye(OBS - NORM)[r.integers(0, OBS - NORM, n)]
    obs = np.concatenate([feats, onehot], 1)
    nxt = np.concatenate([feats + r.normal(0, 0.1, size=feats.shape), onehot], 1)
    act = r.uniform(LOW, HIGH, size=(n, ACT))
    agent.add(obs, act, r.normal(size=n), nxt, r.random(n) < 0.2)


def _torch_nets(agent):
    """Torch copies of the agent's actor and critics (float32 leaves, same values)."""
    import torch

    def leaves(layers, k=None):
        return [
            (torch.tensor(w if k is None else w[k], requires_grad=True),
             torch.tensor(b if k is None else b[k], requires_grad=True))
            for w, b in layers
        ]  # fmt: skip

    return leaves(agent.actor), leaves(agent.critic, 0), leaves(agent.critic, 1)


def _mlp(layers, x, out_tanh=False):
    import torch

    for i, (w, b) in enumerate(layers):
        x = x @ w.T + b
        if i < len(layers) - 1:
            x = torch.relu(x)
    return torch.tanh(x) if out_tanh else x


def _close(a, b, rtol=1e-5):
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    assert a.shape == b.shape
    scale = max(np.abs(b).max(), 1e-12)
    assert np.abs(a - b).max() <= rtol * scale, np.abs(a - b).max() / scale


def test_gradients_and_adam_steps_equal_torch():
    torch = pytest.importorskip("torch")
    agent = _agent(actor_lr=3e-3, critic_lr=2e-3)
    _fill(agent, 300)
    agent.fit_normalizer()
    # perturb the critic so that ReLUs are mixed and the gradients are not tiny
    agent.pq += np.random.default_rng(5).normal(0, 0.1, agent.pq.shape).astype(np.float32)
    obs, act, rew, _, term = agent.rb.sample(64, np.random.default_rng(2))
    y = (rew + (1 - term) * 0.9 * np.random.default_rng(3).normal(size=64)).astype(np.float32)
    mean, std = torch.tensor(agent.obs_mean), torch.tensor(agent.obs_std)
    center, scale = torch.tensor(agent.center32), torch.tensor(agent.scale32)
    low, high = torch.tensor(agent.low32), torch.tensor(agent.high32)
    actor, q1, q2 = _torch_nets(agent)
    to = lambda a: torch.tensor(a)  # noqa: E731

    def q_in(o, a):
        return torch.cat([(o - mean) / std, (a - center) / scale], 1)

    def actor_fn(o):
        return low + (_mlp(actor, (o - mean) / std, out_tanh=True) + 1.0) * 0.5 * (high - low)

    # one critic step (two of Adam, so the moments and bias correction are exercised)
    q_params = [t for wb in (*q1, *q2) for t in wb]
    q_opt = torch.optim.Adam(q_params, lr=2e-3)
    for _ in range(2):
        x = q_in(to(obs), to(act))
        loss = torch.nn.functional.mse_loss(
            _mlp(q1, x).squeeze(1), to(y)
        ) + torch.nn.functional.mse_loss(_mlp(q2, x).squeeze(1), to(y))
        q_opt.zero_grad()
        loss.backward()
        agent.critic_grad(agent._q_input(agent._norm(obs), act), y)
        for k, net in enumerate((q1, q2)):
            for (gw, gb), (w, b) in zip(agent.critic_g, net, strict=True):
                _close(gw[k], w.grad.numpy())
                _close(gb[k], b.grad.numpy())
        q_opt.step()
        agent.q_opt.step(agent.gq)
        for k, net in enumerate((q1, q2)):
            for (w_np, b_np), (w, b) in zip(agent.critic, net, strict=True):
                _close(w_np[k], w.detach().numpy())
                _close(b_np[k], b.detach().numpy())
        assert not np.allclose(agent.pq, agent.pq_t)  # the step moved the weights

    # one actor step through the (new) critic Q1, which gets no gradient
    a_opt = torch.optim.Adam([t for wb in actor for t in wb], lr=3e-3)
    for _ in range(2):
        _close(agent._actor(agent.actor, agent._norm(obs)), actor_fn(to(obs)).detach().numpy())
        loss = -_mlp(q1, q_in(to(obs), actor_fn(to(obs)))).mean()
        a_opt.zero_grad()
        loss.backward()
        agent.actor_grad(agent._norm(obs))
        for (gw, gb), (w, b) in zip(agent.actor_g, actor, strict=True):
            assert np.abs(w.grad.numpy()).max() > 0
            _close(gw, w.grad.numpy())
            _close(gb, b.grad.numpy())
        a_opt.step()
        agent.a_opt.step(agent.ga)
        for (w_np, b_np), (w, b) in zip(agent.actor, actor, strict=True):
            _close(w_np, w.detach().numpy())
            _close(b_np, b.detach().numpy())


def test_the_policy_is_the_actor():
    agent = _agent()
    _fill(agent, 300)
    agent.train(4)
    obs = agent.rb.data[:50, :OBS].astype(np.float64)
    pol = agent.policy()
    assert pol.obs_dim == OBS and pol.hidden == [30, 30]
    assert np.abs(pol.act(obs) - agent.act(obs)).max() < 1e-5  # float64 of the float32 weights
    assert np.all(pol.obs_std[:NORM] != 1.0) and np.all(pol.obs_std[NORM:] == 1.0)


def _run(agent, rounds, seed=4):
    for r in range(rounds):
        _fill(agent, 40, seed=seed + r)
        agent.train(5)


def test_the_same_seed_gives_bit_identical_runs():
    a, b, c = _agent(7), _agent(7), _agent(8)
    for agent in (a, b, c):
        _run(agent, 3)
    for k, v in a.state().items():
        assert np.array_equal(v, b.state()[k]), k
    assert not np.array_equal(a.pq, c.pq)


def test_a_saved_state_resumes_bit_exactly(tmp_path):
    from dirl_cli.run import checkpoint as ck

    whole = _agent(3, buffer_size=130)
    _run(whole, 7)  # 35 gradient steps, 280 rows: the buffer wraps twice
    cut = _agent(3, buffer_size=130)
    _run(cut, 4)  # saved after the first wrap
    assert cut.rb.size == 130 and cut.rb.ptr == 30
    path = tmp_path / "agent.safetensors"
    ck.save_tensors(path, cut.state())
    fresh = _agent(3, buffer_size=130)
    fresh.load_state(ck.load_tensors(path))
    for r in range(4, 7):
        _fill(fresh, 40, seed=4 + r)
        fresh.train(5)
    want, got = whole.state(), fresh.state()
    assert want.keys() == got.keys()
    for k in want:
        assert want[k].dtype == got[k].dtype and np.array_equal(want[k], got[k]), k
    obs = whole.rb.data[:10, :OBS]
    assert np.array_equal(
        whole.act(obs, np.random.default_rng(0)), fresh.act(obs, np.random.default_rng(0))
    )


def test_a_state_that_does_not_fit_is_refused():
    state = _agent().state()
    other = TD3Agent(OBS, ACT, LOW, HIGH, TD3Config(hidden=(20,), buffer_size=500),
                     np.random.default_rng(0), NORM)  # fmt: skip
    with pytest.raises(ValueError, match=r"td3\.pa"):
        other.load_state(state)
    with pytest.raises(ValueError, match="torch TD3 agent"):
        _agent().load_state({"qf1.0.weight": np.zeros((30, 10), np.float32), **state})
