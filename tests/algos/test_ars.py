"""ARS V2-t: solves a rooms edge, is deterministic, counts every step, batches correctly."""

from __future__ import annotations

import dataclasses
import json
import types
from typing import Annotated, Union, get_args, get_origin, get_type_hints

import numpy as np
import pytest

from dirl_cli.algos import ars
from dirl_cli.algos.ars import ARSConfig, evaluate_success, learn
from dirl_cli.algos.base import DEFAULT_EPISODES
from dirl_cli.algos.nets import MLPPolicy
from dirl_cli.envs.edge import EdgeTask, EdgeVecEnv, roll_out
from dirl_cli.envs.rooms.envdef import RoomsEnvDef
from dirl_cli.envs.rooms.predicates import REGISTRY
from dirl_cli.envs.rooms.sim import RoomsSim
from dirl_cli.files.dataclass_yaml import Range
from dirl_cli.files.dataclass_yaml import field_problems as problems

ROOMS2 = RoomsEnvDef(grid=(2, 2))
NINE = RoomsEnvDef(
    grid=(3, 3), blocked_doors=(((0, 1), (1, 1)), ((0, 2), (1, 2)), ((1, 1), (2, 1)))
)


def always(obs: np.ndarray) -> np.ndarray:
    return np.full(len(obs), np.inf)


class CountingSim(RoomsSim):
    """RoomsSim that counts the rows it really steps."""

    stepped = 0

    def step(self, actions, active=None):
        self.stepped += len(actions) if active is None else int(np.count_nonzero(active))
        return super().step(actions, active)


def next_room_edge(seed: int, pool: int = 1000, target=(1, 0), horizon: int = 21) -> EdgeTask:
    """From the start box of (0, 0) to the centre of the next room up."""
    sim = CountingSim(ROOMS2)
    return EdgeTask(
        sim=sim,
        start_states=sim.initial_states(pool, np.random.default_rng([seed, 7])),
        target=REGISTRY.get("reach").bind(target, ROOMS2),
        safe_first=always,
        safe_second=None,
        horizon=horizon,
        needs_step=False,
    )


def test_config_defaults_are_the_papers():
    cfg = ARSConfig()
    assert (cfg.directions, cfg.top, cfg.noise, cfg.step_size, cfg.hidden) == (
        30,
        15,
        0.05,
        0.3,
        (30, 30),
    )
    assert cfg.iterations() == DEFAULT_EPISODES // 60  # the budget: train.episodes_per_edge
    assert cfg.iterations(600) == 10
    names = [f.name for f in dataclasses.fields(cfg)]
    assert "episodes" not in names and "iterations" not in names  # no second budget
    assert names[:5] == ["directions", "top", "noise", "step_size", "hidden"]  # ARSUpdate's


def test_every_number_of_the_config_declares_its_range():
    """A task file's `train.ars` is checked field by field at load time: every int or float
    setting carries a Range (an Optional one too), so none is accepted unchecked."""
    hints = get_type_hints(ARSConfig, include_extras=True)
    for f in dataclasses.fields(ARSConfig):
        tp = hints[f.name]
        union = get_origin(tp) in (Union, types.UnionType)
        options = [a for a in get_args(tp) if a is not type(None)] if union else [tp]
        for opt in options:
            base = get_args(opt)[0] if get_origin(opt) is Annotated else opt
            if base in (int, float):
                assert get_origin(opt) is Annotated and any(
                    isinstance(m, Range) for m in opt.__metadata__
                ), f"ARSConfig.{f.name} declares no Range"
    assert {f for f, _ in problems(ARSConfig(directions=0))} == {"directions", "top"}


def test_solves_the_next_room_edge():
    task = next_room_edge(0)
    res = learn(task, ARSConfig(), np.random.default_rng(0))
    assert isinstance(res.policy, MLPPolicy)
    assert res.policy.hidden == [30, 30] and res.policy.activation == "relu"
    fresh = next_room_edge(1, pool=500)
    rate, _ = evaluate_success(res.policy, fresh, 500, np.random.default_rng(2))
    assert rate >= 0.98
    assert len(res.log) < ARSConfig().iterations()  # stopped early on a passing check
    assert res.log[-1]["check_success"] == 1.0


def test_learns_the_obstacle_edge_of_nine_rooms():
    """The edge the original could not learn: to (2, 0) around the centre of (1, 0)."""
    sim = RoomsSim(NINE)
    goal, safe = REGISTRY.get("reach").bind((2, 0), NINE), REGISTRY.get("avoid").bind((1, 0), NINE)

    def make(seed, pool):
        starts = sim.initial_states(pool, np.random.default_rng(seed))
        return EdgeTask(sim, starts, lambda o: np.minimum(goal(o), safe(o)), safe, None, 21, False)

    res = learn(make(1, 5000), ARSConfig(step_size=1.0), np.random.default_rng(0))
    rate, _ = evaluate_success(res.policy, make(2, 500), 500, np.random.default_rng(3))
    assert rate >= 0.99


def test_same_seed_same_weights():
    cfg = ARSConfig(stop_success=None)
    a = learn(next_room_edge(0), cfg, np.random.default_rng(5), episodes=600)
    b = learn(next_room_edge(0), cfg, np.random.default_rng(5), episodes=600)
    c = learn(next_room_edge(0), cfg, np.random.default_rng(6), episodes=600)
    for wa, wb in zip(
        a.policy.weights + a.policy.biases, b.policy.weights + b.policy.biases, strict=True
    ):
        assert np.array_equal(wa, wb)
    assert np.array_equal(a.policy.obs_mean, b.policy.obs_mean)
    assert a.log == b.log and a.env_steps == b.env_steps
    assert not np.array_equal(a.policy.weights[0], c.policy.weights[0])


def test_init_continues_the_run_exactly():
    """5 + 5 iterations with init= (one generator throughout) are the 10-iteration run:
    the weights and the running observation statistics carry over, nothing else differs."""
    cfg = ARSConfig(stop_success=None)
    whole = learn(next_room_edge(0), cfg, np.random.default_rng(5), episodes=600)
    rng = np.random.default_rng(5)
    first = learn(next_room_edge(0), cfg, rng, episodes=300)
    second = learn(next_room_edge(0), cfg, rng, episodes=300, init=first)
    assert first.state["obs_stat"][0] < second.state["obs_stat"][0] == whole.state["obs_stat"][0]
    for a, b in zip(whole.policy.weights + whole.policy.biases,
                    second.policy.weights + second.policy.biases, strict=True):  # fmt: skip
        assert np.array_equal(a, b)
    assert np.array_equal(whole.policy.obs_std, second.policy.obs_std)
    assert [r["mean_return"] for r in whole.log[5:]] == [r["mean_return"] for r in second.log]
    # the initial result is not changed by continuing from it
    again = learn(next_room_edge(0), cfg, np.random.default_rng(5), episodes=300)
    assert np.array_equal(again.policy.weights[0], first.policy.weights[0])


def test_init_must_fit_the_task_and_settings():
    cfg = ARSConfig(stop_success=None)
    first = learn(next_room_edge(0), cfg, np.random.default_rng(0), episodes=60)
    with pytest.raises(ValueError, match="initial policy is 2 -> \\[30, 30\\]"):
        learn(next_room_edge(0), ARSConfig(hidden=(8,)), np.random.default_rng(0), init=first)
    bare = dataclasses.replace(first, state=None)
    with pytest.raises(ValueError, match="no observation statistics"):
        learn(next_room_edge(0), ARSConfig(), np.random.default_rng(0), init=bare)


def test_every_simulated_step_is_counted():
    task = next_room_edge(0)
    res = learn(
        task, ARSConfig(check_trigger=0.0, check_every=1), np.random.default_rng(0), episodes=1200
    )
    assert any("check_success" in row for row in res.log)  # check rollouts happened
    assert res.env_steps == task.sim.stepped
    assert res.log[-1]["env_steps"] == res.env_steps
    steps = [row["env_steps"] for row in res.log]
    assert steps == sorted(steps)


def test_budget_log_and_callback():
    task = next_room_edge(0)
    res = learn(task, ARSConfig(stop_success=None), np.random.default_rng(0), episodes=60 * 7 + 5)
    assert [row["iteration"] for row in res.log] == list(range(1, 8))
    json.dumps(res.log)  # JSON-able rows
    for key in ("iteration", "iterations", "env_steps", "mean_return", "success_rate"):
        assert key in res.log[0]
    assert res.log[0]["iterations"] == 7
    seen = []

    def stop_at_three(info):
        seen.append(info["iteration"])
        return info["iteration"] < 3

    res = learn(
        task, ARSConfig(stop_success=None), np.random.default_rng(0), stop_at_three, episodes=6000
    )
    assert seen == [1, 2, 3] and len(res.log) == 3


def test_batched_rollout_matches_each_policy():
    """Row p of the stacked forward pass is policy p's own act(), episode for episode."""
    task = next_room_edge(0, target=(0, 1))
    rng = np.random.default_rng(0)
    mean, std = np.array([4.0, 4.5]), np.array([0.7, 2.0])
    low, high = task.sim.act_low, task.sim.act_high
    dims = [2, 30, 30, 2]
    policies = []
    for _ in range(6):
        ws = [rng.normal(0, 0.5, (dims[i + 1], dims[i])) for i in range(3)]
        bs = [rng.normal(0, 0.5, dims[i + 1]) for i in range(3)]
        params = [p for w, b in zip(ws, bs, strict=True) for p in (w.T.copy(), b)]
        policies.append(ars._policy(params, mean, std, low, high))
    weights = [np.stack([pol.weights[i].T for pol in policies]) for i in range(3)]
    biases = [np.stack([pol.biases[i] for pol in policies])[:, None, :] for i in range(3)]
    states = task.start_states[:6]
    env = EdgeVecEnv(task, 6)
    returns, success, visited = ars._rollout_stacked(
        env, weights, biases, mean, std, low, high, states, rng
    )
    seen = []
    for p, pol in enumerate(policies):
        ref = EdgeVecEnv(task, 1)
        obs = ref.reset(rng, states[p : p + 1])
        total, path = 0.0, [obs]
        while not ref.done.all():
            obs, r, _, _ = ref.step(pol.act(obs))
            total += r[0]
            path.append(obs)
        assert returns[p] == pytest.approx(total, rel=1e-12, abs=1e-9)
        assert success[p] == ref.success[0]
        seen.append(np.concatenate(path))
    assert len({round(float(r), 6) for r in returns}) > 1  # the policies really differ
    ref_visited = np.concatenate(seen)
    np.testing.assert_allclose(
        visited[np.lexsort(visited.T)], ref_visited[np.lexsort(ref_visited.T)]
    )


def test_running_stat_matches_numpy():
    rng = np.random.default_rng(0)
    batches = [rng.normal(3.0, 2.0, (k, 3)) for k in (1, 7, 50, 0, 13)]
    stat = ars.RunningStat(3)
    for b in batches:
        stat.push(b)
    allx = np.concatenate(batches)
    mean, std = stat.mean_std(1e-6)
    np.testing.assert_allclose(mean, allx.mean(axis=0))
    np.testing.assert_allclose(std, allx.std(axis=0))
    const = ars.RunningStat(2)
    const.push(np.tile([1.0, 2.0], (5, 1)))
    assert np.array_equal(const.mean_std(1e-6)[1], np.ones(2))  # constant coordinates: unscaled


def test_runs_the_whole_budget_when_no_check_passes():
    task = next_room_edge(0, horizon=4)  # too short to get there: no check can pass
    res = learn(
        task, ARSConfig(check_trigger=0.0, check_every=3), np.random.default_rng(0), episodes=60 * 8
    )
    assert len(res.log) == 8
    assert [row["iteration"] for row in res.log if "check_success" in row] == [1, 4, 7]
    assert all(row["check_episodes"] == 60 for row in res.log if "check_success" in row)  # aborted
    assert res.env_steps == task.sim.stepped


def test_hopeless_needs_a_stalled_closest_approach_and_no_success():
    cfg = ARSConfig(giveup_window=3, giveup_gain=0.1)
    flat = [-5.0] * 6
    assert ars.hopeless(flat, False, cfg)
    assert not ars.hopeless(flat[:5], False, cfg)  # two full windows needed
    assert not ars.hopeless(flat, True, cfg)  # some rollout succeeded once
    assert not ars.hopeless(flat, False, dataclasses.replace(cfg, giveup_window=None))
    # the last window's mean gained 0.6 on a gap of 4.1: more than 10 %, keep going
    assert not ars.hopeless([-5.0] * 3 + [-4.4] * 3, False, cfg)
    assert ars.hopeless([-5.0] * 3 + [-4.7] * 3, False, cfg)  # 0.3 < 0.1 * 4.7
    assert not ars.hopeless([-1.0] * 3 + [0.5] * 3, False, cfg)  # reached it (unsafely)


def test_gives_up_on_an_out_of_reach_target_early():
    task = next_room_edge(0, horizon=4)  # 4 steps cannot reach the next room
    cfg = ARSConfig()
    res = learn(task, cfg, np.random.default_rng(0), episodes=60 * 300)
    w = cfg.giveup_window
    assert res.log[-1].get("gave_up") is True
    assert 2 * w <= len(res.log) < 200  # measured: 174 of the 300 iterations
    assert not any(row["success_rate"] for row in res.log)
    assert sum("gave_up" in row for row in res.log) == 1
    full = learn(
        next_room_edge(0, horizon=4),
        dataclasses.replace(cfg, giveup_window=None),
        np.random.default_rng(0),
        episodes=60 * 300,
    )
    assert len(full.log) == 300 and "gave_up" not in full.log[-1]
    assert full.log[: len(res.log) - 1] == res.log[:-1]  # the test only watches


def test_give_up_settings_are_checked():
    from dirl_cli.files.dataclass_yaml import field_problems as problems

    assert {f for f, _ in problems(ARSConfig(giveup_window=0))} == {"giveup_window"}
    assert {f for f, _ in problems(ARSConfig(giveup_gain=-1.0))} == {"giveup_gain"}
    assert problems(ARSConfig(giveup_window=None)) == []


def _noisy(levels, seed=0):
    """Training success rates around ``levels``: each iteration 60 Bernoulli rollouts."""
    rng = np.random.default_rng(seed)
    return [float(rng.binomial(60, p) / 60) for p in levels]


def test_plateau_stops_on_a_flat_success_rate_not_on_a_slow_rise():
    cfg = ARSConfig()  # the shipped W = 80, z = 3, g = 0.2, floor 0.5
    w = cfg.plateau_window

    def first_stop(rates):
        return next((t for t in range(1, len(rates) + 1) if ars._plateaued(rates[:t], cfg)), None)

    flat = _noisy([0.92] * 500)  # levelled off at 0.92: stops once two windows are full
    t = first_stop(flat)
    assert t is not None and 2 * w <= t < 3 * w
    assert not ars._plateaued(flat[: 2 * w - 1], cfg)  # two full windows needed
    assert not ars._plateaued(flat, dataclasses.replace(cfg, plateau_window=None))
    # a slow rise like 16-rooms blocked seed 3's edge 7-9: 0.955 -> 0.99 over 350 iterations
    rise = _noisy(np.linspace(0.955, 0.99, 350))  # (1 noise draw in 50 would stop)
    assert first_stop(rise) is None
    # and a steeper one from 0.5: no stop while it still climbs
    assert first_stop(_noisy(np.linspace(0.5, 0.95, 300))) is None
    # below the floor the rule never fires, however flat (the obstacle edge's perturbed
    # rollouts succeed ~5 % of the time while its policy succeeds every time)
    assert first_stop(_noisy([0.05] * 500)) is None
    # exact arithmetic: m1 = 0.9, m2 = 0.91, se = 0: gain 0.01 < 0.2 * 0.09 stops; 0.02 does not
    two = dataclasses.replace(cfg, plateau_window=3)
    assert ars._plateaued([0.9] * 3 + [0.91] * 3, two)
    assert not ars._plateaued([0.9] * 3 + [0.92] * 3, two)


def test_plateau_waits_while_the_return_still_rises():
    cfg = ARSConfig()
    w = cfg.plateau_window
    flat = _noisy([0.92] * (2 * w))
    rng = np.random.default_rng(3)
    level = list(rng.normal(-5.0, 0.5, 2 * w))
    rising = list(np.linspace(-8.0, -4.0, 2 * w) + rng.normal(0.0, 0.5, 2 * w))
    assert ars._plateaued(flat, cfg) and ars._plateaued(flat, cfg, level)
    assert not ars._plateaued(flat, cfg, rising)  # the shaped return is still improving


def test_plateau_only_watches_until_it_stops():
    task = next_room_edge(0)
    cfg = ARSConfig(stop_success=None, plateau_window=5, plateau_gain=1.0, plateau_floor=0.0)
    res = learn(task, cfg, np.random.default_rng(0), episodes=60 * 100)
    assert res.log[-1].get("plateaued") is True and len(res.log) < 100
    assert sum("plateaued" in row for row in res.log) == 1
    full = learn(
        next_room_edge(0),
        dataclasses.replace(cfg, plateau_window=None),
        np.random.default_rng(0),
        episodes=60 * 100,
    )
    assert len(full.log) == 100
    assert full.log[: len(res.log) - 1] == res.log[:-1]
    assert res.log[-1] == full.log[len(res.log) - 1] | {"plateaued": True}


def test_plateau_settings_are_checked():
    from dirl_cli.files.dataclass_yaml import field_problems as problems

    assert {f for f, _ in problems(ARSConfig(plateau_window=1))} == {"plateau_window"}
    assert {f for f, _ in problems(ARSConfig(plateau_gain=1.5))} == {"plateau_gain"}
    assert {f for f, _ in problems(ARSConfig(plateau_floor=-0.1))} == {"plateau_floor"}
    assert {f for f, _ in problems(ARSConfig(plateau_noise=-1.0))} == {"plateau_noise"}
    assert problems(ARSConfig(plateau_window=None)) == []


def test_check_rollouts_give_what_roll_out_gives():
    """The early-stop check with its batches stepped together: the same successes, rollouts,
    counted env steps and random stream as roll_out's batches one after another, whether
    it stops after the first batch, a later one or runs them all."""
    cfg = ARSConfig(directions=12, top=6, step_size=1.0, stop_success=None)
    task = next_room_edge(3, target=(0, 1))
    stops = set()
    for iters in (1, 8, 40):
        policy = learn(next_room_edge(0, target=(0, 1)), cfg, np.random.default_rng(4),
                       episodes=24 * iters).policy  # fmt: skip
        for need in (0, 300, 450, 490, 498):
            a, b = np.random.default_rng(need), np.random.default_rng(need)
            env_a, env_b = EdgeVecEnv(task, 24), EdgeVecEnv(task, 24)
            wins, tried, steps = roll_out(task, policy, 500, a, env=env_a, need=need)
            assert ars.check_rollouts(task, policy, 500, b, env_b, need) == (wins, tried)
            assert env_b.steps_taken == env_a.steps_taken == steps
            assert a.bit_generator.state == b.bit_generator.state
            stops.add("first" if tried == 24 else "all" if tried >= 500 else "later")
    assert stops == {"first", "later", "all"}


class _RowsUndeclared:
    """A simulator that does not say its rows are plain arrays (as a pool of env instances)."""

    def __init__(self, sim):
        self._sim = sim

    def __getattr__(self, name):
        if name == "array_rows":
            raise AttributeError(name)
        return getattr(self._sim, name)


def test_check_rollouts_stack_only_array_rows(monkeypatch):
    """A simulator without ArrayRows (an env instance or a physics state per row) is never
    asked for more rows than the check's own batch: its check is roll_out's, the same
    numbers."""
    import dataclasses

    cfg = ARSConfig(directions=12, top=6, step_size=1.0, stop_success=None)
    policy = learn(next_room_edge(0, target=(0, 1)), cfg, np.random.default_rng(4),
                   episodes=24 * 8).policy  # fmt: skip
    task = next_room_edge(3, target=(0, 1))
    sizes = []
    real = ars.EdgeVecEnv
    monkeypatch.setattr(ars, "EdgeVecEnv", lambda t, n: sizes.append(n) or real(t, n))
    stacked = ars.check_rollouts(task, policy, 500, np.random.default_rng(7), real(task, 24), 0)
    assert max(sizes) > 24  # rooms: the batches after the first, stacked
    sizes.clear()
    plain = dataclasses.replace(task, sim=_RowsUndeclared(task.sim))
    assert (
        ars.check_rollouts(plain, policy, 500, np.random.default_rng(7), real(plain, 24), 0)
        == stacked
    )
    assert sizes == []
