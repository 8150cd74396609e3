"""TD3: the paper's defaults, the numpy policy it returns, terminals, and a rooms edge."""

from __future__ import annotations

import dataclasses
import itertools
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


@pytest.mark.parametrize("bf16", [False, True])
def test_seeded_runs_are_identical(bf16):
    # hidden 32 > Products.THIN: the products go through oneDNN (float32) or bfloat16
    cfg = dataclasses.replace(SMALL, learning_starts=100, hidden=(32, 32), batch_size=32, bf16=bf16)
    pols = []
    for _ in range(2):
        task = rooms_edge(np.random.default_rng(0))
        pols.append(learn(task, cfg, np.random.default_rng(7), episodes=24).policy)
    a, b = pols
    for x, y in zip(a.weights + a.biases, b.weights + b.biases, strict=True):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(a.obs_std, b.obs_std)


# Trains the same edge (float32 through oneDNN, then bfloat16) in a fresh process and prints
# the sha256 of each policy's weights; with "prior", the process first runs other work: products
# of other shapes and dtypes on two threads (oneDNN's and MKL's primitive caches, thread
# pools), scattered allocations, and a TD3 run of another edge in the other precision.
_REPEAT = """
import hashlib, sys
import numpy as np, torch
sys.path.insert(0, sys.argv[1])
import dataclasses
from tests.algos.test_td3 import SMALL, rooms_edge
from dirl_cli.algos.td3 import learn
cfg = dataclasses.replace(SMALL, learning_starts=100, hidden=(48, 48), batch_size=48)
if sys.argv[2] == "prior":
    torch.set_num_threads(2)
    lp = torch.ops.mkldnn._linear_pointwise
    for n in (3, 48, 49, 300):
        x, w = torch.randn(n, 50), torch.randn(48, 50)
        lp(x, w, None, "relu", [], ""); x.bfloat16() @ w.bfloat16().t()
        torch.bmm(torch.randn(2, n, 48), torch.randn(2, 48, 48))
    junk = [torch.empty(int(k)) for k in np.random.default_rng(1).integers(1, 10**5, 200)]
    learn(rooms_edge(np.random.default_rng(5), target=(0, 1)), cfg, np.random.default_rng(3),
          episodes=16)
for bf16 in (False, True):
    res = learn(rooms_edge(np.random.default_rng(0)), dataclasses.replace(cfg, bf16=bf16),
                np.random.default_rng(7), episodes=24)
    h = hashlib.sha256()
    for t in res.policy.weights + res.policy.biases + [res.policy.obs_std]:
        h.update(t.tobytes())
    print(bf16, h.hexdigest(), res.log[-1]["gradient_steps"])
"""


def test_an_edge_repeats_in_other_processes_after_other_work():
    """The edge store's reuse and exact resume take an edge key to one result: the same edge
    trained in two fresh processes, one of them after other torch work and at another
    OMP_NUM_THREADS, gives bit-identical weights (float32 and bfloat16 products)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = str(Path(__file__).resolve().parents[2])
    outs = []
    for prior, threads in (("none", "1"), ("prior", "2")):
        env = {**os.environ, "OMP_NUM_THREADS": threads, "PYTHONPATH": root}
        run = subprocess.run([sys.executable, "-c", _REPEAT, root, prior], env=env, cwd=root,
                             capture_output=True, text=True, timeout=120)  # fmt: skip
        assert run.returncode == 0, run.stderr[-2000:]
        outs.append(run.stdout.split())
    assert len(outs[0]) == 6 and int(outs[0][2]) > 100  # both precisions trained
    assert outs[0] == outs[1]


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


def test_twin_critic_is_two_critics():
    """The twin network computes what two separately built critics do, from the same
    generator state, float32 and bfloat16; its first() is Q1, on views of the pair's
    tensors."""
    x = torch.randn(64, 7)
    torch.manual_seed(3)
    ws, bs = td3.twin_critic_weights(7, (32, 32))
    torch.manual_seed(3)
    pair = [torch.nn.Sequential(torch.nn.Linear(7, 32), torch.nn.ReLU(), torch.nn.Linear(32, 32),
                                torch.nn.ReLU(), torch.nn.Linear(32, 1)) for _ in range(2)]  # fmt: skip
    for bf16 in (False, True):
        twin = td3.MLP(ws, bs, td3.Products(bf16))
        with torch.no_grad():
            q = td3.TD3Step.q(twin, x)
            assert q.shape == (2, 64) and q.dtype == torch.float32
            tol = {"rtol": 2e-2, "atol": 2e-2} if bf16 else {}
            for c, net in enumerate(pair):
                torch.testing.assert_close(q[c], net(x).squeeze(1), **tol)
            q1 = twin.first()
            torch.testing.assert_close(q1.forward(x, q1.cast())[-1].squeeze(1), q[0])
    assert q1.ws[0].data_ptr() == ws[0].data_ptr()


def _mlp_and_module(dims, bf16=False):
    torch.manual_seed(0)
    layers = [torch.nn.Linear(i, o) for i, o in itertools.pairwise(dims)]
    mlp = td3.MLP([m.weight.detach().clone() for m in layers],
                  [m.bias.detach().clone() for m in layers], td3.Products(bf16))  # fmt: skip
    return mlp, layers


def _autograd(layers, x):
    h = x
    for i, m in enumerate(layers):
        h = m(h)
        if i < len(layers) - 1:
            h = torch.relu(h)
    return h


@pytest.mark.parametrize("twin", [False, True])
@pytest.mark.parametrize("bf16", [False, True])
def test_written_out_gradients_are_autograds(bf16, twin):
    """MLP.backward gives the weight, bias and input gradients autograd gives, float32
    (oneDNN's products: float rounding) and bfloat16 (the products' rounding), for one
    network and for a twin pair on a shared input (the second half: other weights)."""
    dims = [35, 64, 48, 1]  # wide layers through the products, the last one thin
    mlp, layers = _mlp_and_module(dims, bf16)
    x = torch.randn(128, 35)
    g = torch.randn(128, 1)
    if twin:
        other = [torch.randn_like(t) * 0.2 for t in mlp.params()]
        mlp = td3.MLP([torch.stack([w, o]) for w, o in zip(mlp.ws, other[::2], strict=True)],
                      [torch.stack([b, o])[:, None] for b, o in zip(mlp.bs, other[1::2], strict=True)],
                      mlp.p)  # fmt: skip
        g2 = torch.stack([g, torch.randn(128, 1)])
    with torch.no_grad():
        wb = mlp.cast()
        hs = mlp.forward(x, wb)
        grads, gx = mlp.backward(hs, g2 if twin else g, wb, input_grad=True)
        assert mlp.backward(hs, g2 if twin else g, wb, weights=False)[1] is None
    if twin:  # the first half against autograd, the second's output against the first's
        assert hs[-1].shape == (2, 128, 1) and gx.shape == (2, 128, 35)
        grads = [t[0, 0] if i % 2 else t[0] for i, t in enumerate(grads)]  # bias: (2, 1, out)
        hs, gx = [h if h.dim() == 2 else h[0] for h in hs], gx[0]
    xr = x.clone().requires_grad_()
    y = _autograd(layers, xr)
    (y * g).sum().backward()
    want = [t.grad for m in layers for t in (m.weight, m.bias)]
    assert all(g.dtype == torch.float32 for g in grads)
    pairs = [(hs[-1].float(), y.detach()), *zip(grads, want, strict=True), (gx.float(), xr.grad)]
    for got, ref in pairs:
        if bf16:  # rounded activations flip a few ReLUs near 0: a few % of the whole
            assert float((got - ref).norm() / ref.norm()) < 0.1  # (a wrong gradient: ~1)
        else:
            torch.testing.assert_close(got, ref, rtol=1e-4, atol=1e-5)


def _reference_step(nets, opts, cfg, batch, noise, step, center, scale, low, high):
    """The TD3 update as autograd computes it (the learner before the gradients were
    written out): nets = (actor, actor_target, q1, q2, q1_target, q2_target) as lists of
    nn.Linear, the actor's tanh head scaled to [low, high]."""
    actor, actor_t, q1, q2, q1_t, q2_t = nets
    obs, act, rew, next_obs, term = batch

    def pi(layers, x):
        return low + (torch.tanh(_autograd(layers, x)) + 1.0) * 0.5 * (high - low)

    with torch.no_grad():
        next_act = torch.maximum(torch.minimum(pi(actor_t, next_obs) + noise, high), low)
        xn = torch.cat([next_obs, (next_act - center) / scale], 1)
        qn = torch.minimum(_autograd(q1_t, xn), _autograd(q2_t, xn)).squeeze(1)
        y = rew + (1.0 - term) * cfg.gamma * qn
    x = torch.cat([obs, (act - center) / scale], 1)
    loss = sum(((_autograd(q, x).squeeze(1) - y) ** 2).mean() for q in (q1, q2))
    opts[0].zero_grad()
    loss.backward()
    opts[0].step()
    if step % cfg.policy_delay == 0:
        a = (pi(actor, obs) - center) / scale
        actor_loss = -_autograd(q1, torch.cat([obs, a], 1)).mean()
        opts[1].zero_grad()
        actor_loss.backward()
        for t in [p for q in (q1, q2) for m in q for p in m.parameters()]:
            t.grad = None  # the actor's loss trains only the actor
        opts[1].step()
        with torch.no_grad():
            online = [p for n in (actor, q1, q2) for m in n for p in m.parameters()]
            target = [p for n in (actor_t, q1_t, q2_t) for m in n for p in m.parameters()]
            torch._foreach_lerp_(target, online, cfg.tau)


def test_a_step_is_the_autograd_update():
    """Four TD3Steps (float32) move the actor, the critics and the targets as the autograd
    update does from the same weights, batches and smoothing noise, up to float rounding."""
    cfg = TD3Config(hidden=(32, 32), batch_size=64)
    rng = np.random.default_rng(0)
    low, high = np.array([-1.0, 0.0]), np.array([1.0, 2.0])
    center, scale = (high + low) / 2, (high - low) / 2
    actor = to_torch_module(init_mlp(5, 2, cfg.hidden, low, high, rng))
    actor_t = to_torch_module(init_mlp(5, 2, cfg.hidden, low, high, rng))
    step = td3.TD3Step(actor, actor_t, 5, 2, cfg, center, scale, seed=4)

    def copy_net(ws, bs):
        out = []
        for w, b in zip(ws, bs, strict=True):
            m = torch.nn.Linear(w.shape[1], w.shape[0])
            with torch.no_grad():
                m.weight.copy_(w)
                m.bias.copy_(b)
            out.append(m)
        return out

    def halves(twin):  # Q1's and Q2's (out, in) weights and (out,) biases
        return [([w[c] for w in twin.ws], [b[c, 0] for b in twin.bs]) for c in (0, 1)]

    mine = [(step.actor.ws, step.actor.bs), (step.actor_target.ws, step.actor_target.bs),
            *halves(step.critic), *halves(step.critic_target)]  # fmt: skip
    nets = [copy_net(ws, bs) for ws, bs in mine]
    for n in nets[1::1][:1] + nets[4:]:
        for m in n:
            m.requires_grad_(False)
    opts = [torch.optim.Adam([p for q in nets[2:4] for m in q for p in m.parameters()],
                             lr=cfg.critic_lr, **td3._fused_adam()),
            torch.optim.Adam([p for m in nets[0] for p in m.parameters()], lr=cfg.actor_lr,
                             **td3._fused_adam())]  # fmt: skip
    t = lambda a: torch.as_tensor(a, dtype=torch.float32)  # noqa: E731
    for i in range(1, 5):
        obs, next_obs = t(rng.normal(size=(64, 5))), t(rng.normal(size=(64, 5)))
        act = t(rng.uniform(low, high, size=(64, 2)))
        rew, term = t(rng.normal(size=64)), t(rng.random(64) < 0.2)
        gen = torch.Generator().manual_seed(i)
        noise = (torch.randn((64, 2), generator=torch.Generator().manual_seed(i))
                 * cfg.policy_noise).clamp(-cfg.noise_clip, cfg.noise_clip) * t(scale)  # fmt: skip
        step(i, obs, act, rew, next_obs, term, gen)  # obs_mean 0, obs_std 1: no normalisation
        _reference_step(nets, opts, cfg, (obs, act, rew, next_obs, term), noise, i,
                        t(center), t(scale), t(low), t(high))  # fmt: skip
    mine = [(step.actor.ws, step.actor.bs), (step.actor_target.ws, step.actor_target.bs),
            *halves(step.critic), *halves(step.critic_target)]  # fmt: skip
    for (ws, bs), ref in zip(mine, nets, strict=True):
        got_all = [t for wb in zip(ws, bs, strict=True) for t in wb]
        for got, want in zip(got_all, [p for m in ref for p in m.parameters()], strict=True):
            torch.testing.assert_close(got, want.detach(), rtol=1e-4, atol=1e-5)
    # and the actor module the learner returns is the trained actor
    torch.testing.assert_close(actor.layers[0].weight.detach(), step.actor.ws[0])


@pytest.mark.parametrize("bf16", [False, True])
def test_steps_fit_the_critics_on_a_fixed_batch(bf16):
    """Repeated steps on one batch drive the critics' squared error down (float32, bf16)."""
    cfg = TD3Config(hidden=(64, 64), batch_size=128, bf16=bf16, gamma=0.0)
    rng = np.random.default_rng(1)
    low, high = -np.ones(2), np.ones(2)
    actor = to_torch_module(init_mlp(5, 2, cfg.hidden, low, high, rng))
    step = td3.TD3Step(actor, to_torch_module(init_mlp(5, 2, cfg.hidden, low, high, rng)),
                       5, 2, cfg, np.zeros(2), np.ones(2), seed=0)  # fmt: skip
    obs = torch.randn(128, 5)
    act = torch.rand(128, 2) * 2 - 1
    rew = torch.sin(obs[:, 0]) + act[:, 1]  # gamma 0: Q is the reward
    x = torch.cat([obs, act], 1)

    def err():
        with torch.no_grad():
            return float(((step.q(step.critic, x) - rew) ** 2).mean(1).max())

    before = err()
    gen = torch.Generator().manual_seed(0)
    for i in range(1, 301):
        step(i, obs, act, rew, obs, torch.zeros(128), gen)
    assert err() < 0.05 * before, (bf16, before, err())


@pytest.mark.slow
def test_learns_a_rooms_edge_in_bf16():
    rng = np.random.default_rng(0)
    task = rooms_edge(rng)
    res = learn(task, dataclasses.replace(SMALL, bf16=True), rng, episodes=160)
    assert success_rate(task, res.policy, 300, np.random.default_rng(1)) >= 0.9


def test_without_stop_success_it_never_checks_and_spends_every_episode():
    res = learn(rooms_edge(np.random.default_rng(0)), SMALL, np.random.default_rng(0), episodes=40)
    assert res.log[-1]["iteration"] == 40
    assert not any(k in r for r in res.log for k in ("check_success", "plateaued", "gave_up"))


def test_with_stop_success_it_stops_at_a_passed_check_and_returns_the_best_checked():
    rng = np.random.default_rng(0)
    task = rooms_edge(rng)
    cfg = dataclasses.replace(SMALL, stop_success=0.9, check_every=1, check_episodes=100)
    res = learn(task, cfg, rng, episodes=400)
    last = res.log[-1]
    assert last["check_success"] >= 0.9 and last["iteration"] < 400
    assert res.env_steps == last["env_steps"] > last["transitions"]  # the checks' steps too
    assert success_rate(task, res.policy, 300, np.random.default_rng(1)) >= 0.85


def test_it_stops_on_a_stall_and_gives_up_on_a_target_it_never_reaches():
    # reach(1, 1) is two doors away: never reached within 4 steps
    far = rooms_edge(np.random.default_rng(0), target=(1, 1), horizon=4)
    cfg = dataclasses.replace(SMALL, stop_success=0.9, giveup_window=5, learning_starts=40)
    res = learn(far, cfg, np.random.default_rng(0), episodes=4000)
    assert res.log[-1].get("gave_up") and res.log[-1]["iteration"] < 4000
    # a bar it cannot pass (1.0 of 500 from a sloppy start) and a stall after one check
    task = rooms_edge(np.random.default_rng(0))
    cfg = dataclasses.replace(SMALL, stop_success=1.0, check_every=1, check_trigger=0.0,
                              stall_checks=1, learning_starts=40)  # fmt: skip
    res = learn(task, cfg, np.random.default_rng(0), episodes=4000)
    assert res.log[-1].get("plateaued") and len([r for r in res.log if "check_success" in r]) >= 2


def test_checks_stay_within_three_rollouts_per_episode_of_the_budget():
    """A check that could take the checks past 3 x the budget's episodes is skipped, so a
    record stays inside the edge store's bound (its env steps within 4 x the budget's)."""
    cfg = dataclasses.replace(SMALL, stop_success=1.0, check_every=1, check_trigger=0.0,
                              check_episodes=100, learning_starts=40)  # fmt: skip
    res = learn(rooms_edge(np.random.default_rng(0)), cfg, np.random.default_rng(0), episodes=80)
    checked = [r["check_episodes"] for r in res.log if "check_episodes" in r]
    assert checked and sum(checked) <= 3 * 80
    assert len(checked) < len(res.log) - 1  # checks skipped after the warm-up's iteration
    assert len(res.log) == 80 // SMALL.n_envs  # the budget spent: checks skipped, not stopped
