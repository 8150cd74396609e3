"""The Double DQN edge learner (issue 27: a learner for Discrete worlds where ARS is not
enough): it learns a CartPole edge, its seeded runs repeat, its policy keeps the greedy
action through the MLPPolicy head, it refuses continuous worlds, and a weak path edge of a
Discrete world is retried with it (one of a continuous world with TD3), and a run cut before
such a retry resumes to the run that was not cut."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import torch

pytest.importorskip("gymnasium")
from dirl_cli.algos.ars import evaluate_success
from dirl_cli.algos.dqn import DQNConfig, greedy_policy, learn
from dirl_cli.core.errors import TrainingError
from dirl_cli.lifecycle.train import train
from dirl_cli.methods.dirl import DiRL
from dirl_cli.methods.edges import (
    TD3_RETRY,
    TD3_RETRY_EPISODES,
    TD3_RETRY_STEPS,
    edge_task,
    weak_retry_episodes,
    weak_retry_learner,
)
from dirl_cli.run.checkpoint import read_manifest
from dirl_cli.spec.printer import to_text
from dirl_cli.task.bind import bind_task
from dirl_cli.task.catalog import shipped_tasks
from dirl_cli.task.config import load_task

SMALL = DQNConfig(
    hidden=(32,), learning_starts=200, eps_steps=2000, check_every=2, check_episodes=50,
    stop_success=0.9, target_every=50,
)  # fmt: skip


def _cartpole(tmp_path, spec: str = "right_of(0.1)", train_line: str = ""):
    f = tmp_path / "t.yaml"
    f.write_text(f"env: cartpole\nspec: {spec}\n{train_line}")
    b = bind_task(load_task(f))
    return b, b.graph.outgoing(b.graph.initial)[0]


def test_it_learns_a_cartpole_edge_and_stops_at_the_check(tmp_path):
    b, edge = _cartpole(tmp_path)
    task = edge_task(b, edge, b.sim.initial_states(200, np.random.default_rng(0)))
    res = learn(task, SMALL, np.random.default_rng(1), episodes=800)
    b.close()
    last = res.log[-1]
    assert last["check_success"] >= 0.9 and last["iteration"] < last["iterations"]
    rate, _ = evaluate_success(res.policy, task, 200, np.random.default_rng(2))
    assert rate >= 0.85
    assert res.env_steps == res.log[-1]["env_steps"] > 0


def test_a_seeded_run_repeats_bit_for_bit(tmp_path):
    b, edge = _cartpole(tmp_path)
    task = edge_task(b, edge, b.sim.initial_states(50, np.random.default_rng(0)))
    cfg = replace(SMALL, stop_success=None)
    a = learn(task, cfg, np.random.default_rng(3), episodes=64)
    c = learn(task, cfg, np.random.default_rng(3), episodes=64)
    b.close()
    assert a.env_steps == c.env_steps and a.log == c.log
    for x, y in zip(
        a.policy.weights + a.policy.biases, c.policy.weights + c.policy.biases, strict=True
    ):
        assert np.array_equal(x, y)


def test_the_policy_keeps_the_greedy_action():
    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Linear(4, 16), torch.nn.ReLU(), torch.nn.Linear(16, 3))
    with torch.no_grad():
        net[2].bias += torch.tensor([50.0, 50.2, 49.9])  # large, nearly equal Q-values
    rng = np.random.default_rng(0)
    mean, std = rng.normal(size=4), rng.uniform(0.5, 2.0, size=4)
    pol = greedy_policy(net, mean, std, -np.ones(3), np.ones(3), rng.normal(size=(256, 4)))
    obs = rng.normal(scale=3.0, size=(2000, 4))  # beyond the probe's spread too
    with torch.no_grad():
        q = net(torch.as_tensor((obs - mean) / std, dtype=torch.float32)).numpy()
    scores = pol.act(obs)
    assert np.all(np.abs(scores) < 1.0)  # tanh never rounds a score to +-1 here
    agree = (scores.argmax(1) == q.argmax(1)).mean()
    assert agree > 0.999  # float32 against float64: only exact near-ties may differ


def test_it_refuses_a_world_of_continuous_actions(tmp_path):
    b = bind_task(load_task(shipped_tasks()["pointmass/two-goals"]))
    edge = b.graph.outgoing(b.graph.initial)[0]
    task = edge_task(b, edge, b.sim.initial_states(10, np.random.default_rng(0)))
    with pytest.raises(ValueError, match="Discrete actions only"):
        learn(task, SMALL, np.random.default_rng(0), episodes=8)
    f = tmp_path / "t.yaml"
    f.write_text(
        f"env: {b.task.env_path}\nspec: {json.dumps(to_text(b.task.spec))}\ntrain: {{algo: dqn}}\n"
    )
    b.close()
    rooms = tmp_path / "r.yaml"
    rooms.write_text("env: rooms9\nspec: reach(1, 0)\ntrain: {algo: dqn}\n")
    for task_file in (f, rooms):  # a gymnasium Box world and the rooms kind
        dq = bind_task(load_task(task_file))
        with pytest.raises(
            TrainingError, match=r"\.yaml: `train\.algo: dqn` learns worlds with Discrete"
        ):
            DiRL().check(dq)
        dq.close()


@pytest.mark.parametrize(
    "world, spec, budget, name, mark",
    [("cartpole", "left_of(-0.08)", 60, "dqn", "epsilon"),  # a Discrete world: DQN
     ("rooms9", "reach(1, 0)", 180, "td3", "transitions")],  # continuous: TD3, early stop
)  # fmt: skip
def test_a_weak_path_edge_is_retried_with_a_value_learner(
    tmp_path, world, spec, budget, name, mark
):
    # ARS with one to three iterations leaves the edge below path_target
    f = tmp_path / "t.yaml"
    f.write_text(f"env: {world}\nspec: {spec}\ntrain: {{episodes_per_edge: {budget}}}\n")
    b = bind_task(load_task(f))
    other = weak_retry_learner(b)
    assert other[0] == name and weak_retry_episodes(b) == budget
    if name == "td3":
        assert other[1].stop_success == TD3_RETRY["stop_success"]
    run = tmp_path / "run"
    m = train(b.task, run)
    b.close()
    rec = read_manifest(run).edges["0-1"]
    rows = [json.loads(line) for line in (run / "logs" / "0-1.jsonl").read_text().splitlines()]
    assert rec.retries and rec.retries[0]["attempt"] == 0
    retried = [r for r in rows if r.get("attempt") == 1]
    assert retried and all(mark in r for r in retried)  # the value learner's rows
    assert not any(mark in r for r in rows if "attempt" not in r)  # ARS's first try
    assert retried[-1]["iteration"] <= budget
    assert m.total_env_steps >= sum(r["env_steps"] for r in rec.retries)


def test_a_td3_retry_spends_at_most_its_cap(tmp_path):
    f = tmp_path / "r.yaml"
    f.write_text("env: rooms9\nspec: reach(1, 0)\n")
    b = bind_task(load_task(f))
    assert weak_retry_episodes(b) == TD3_RETRY_EPISODES < b.task.train.episodes_per_edge
    b.close()
    f.write_text("env: rooms9\nspec: reach(1, 0)\ntrain: {steps_per_edge: 200}\n")
    b = bind_task(load_task(f))  # a 200-step world: TD3_RETRY_STEPS' worth
    assert weak_retry_episodes(b) == TD3_RETRY_STEPS // 200 < TD3_RETRY_EPISODES
    b.close()
    b, _ = _cartpole(tmp_path)  # a DQN retry keeps the task's budget
    assert weak_retry_episodes(b) == b.task.train.episodes_per_edge
    b.close()


@pytest.mark.parametrize("world", ["cartpole", "rooms9"])
def test_a_run_cut_before_its_value_learner_retry_resumes_to_the_uninterrupted_run(tmp_path, world):
    """Cut after the weak edge's first try is saved: the resume runs the DQN (CartPole) or
    TD3 (rooms) retry and ends with the records of the run that was not cut."""
    from tests.conftest import StopAfter

    spec, budget = ("left_of(-0.08)", 60) if world == "cartpole" else ("reach(1, 0)", 180)
    f = tmp_path / "t.yaml"
    f.write_text(f"env: {world}\nspec: {spec}\ntrain: {{episodes_per_edge: {budget}}}\n")
    whole = train(load_task(f), tmp_path / "whole")
    assert whole.edges["0-1"].retries  # the retry ran
    with pytest.raises(KeyboardInterrupt):
        train(load_task(f), tmp_path / "cut", callback=StopAfter(1, "on_edge_end"))
    assert not read_manifest(tmp_path / "cut").edges["0-1"].retries
    m = train(run_dir=tmp_path / "cut", resume=True)
    for k, r in whole.edges.items():
        assert m.edges[k].to_json() | {"wall_s": 0} == r.to_json() | {"wall_s": 0}, k
    assert m.total_env_steps == whole.total_env_steps


def test_a_resumed_run_keeps_the_store_key_of_a_capped_td3_retry(tmp_path, monkeypatch):
    """A TD3 retry keyed on its capped budget: a run cut after it and resumed finds that key
    again, so the retried edge and the edges after it stay in the store."""
    from dirl_cli.methods import edges
    from dirl_cli.store import EdgeStore
    from tests.conftest import StopAfter

    monkeypatch.setattr(edges, "TD3_RETRY_EPISODES", 100)  # below the task's 300
    f = tmp_path / "t.yaml"  # tests/methods/test_weak_edges.py's task: 0-1 is retried
    f.write_text('env: rooms9\nspec: "reach(1, 0); reach(2, 0)"\n'
                 "train: {episodes_per_edge: 300, estimate_episodes: 50, steps_per_edge: 21, "
                 "ars: {giveup_window: null, plateau_window: null, stop_success: null}}\n")  # fmt: skip
    whole_store = EdgeStore(tmp_path / "whole-store")
    whole = train(load_task(f), tmp_path / "whole", store=whole_store)
    assert whole.edges["0-1"].retries  # the retry ran, on 100 episodes
    store = EdgeStore(tmp_path / "store")
    with pytest.raises(KeyboardInterrupt):  # 0-1, 1-2, then the retry of 0-1
        train(load_task(f), tmp_path / "cut", callback=StopAfter(3, "on_edge_end"), store=store)
    m = train(run_dir=tmp_path / "cut", resume=True, store=store)
    assert {k: r.store_key for k, r in m.edges.items()} == {
        k: r.store_key for k, r in whole.edges.items()
    }
    assert len(list(store.records())) == len(list(whole_store.records()))
