"""An edge whose target joins atoms in different units is rewarded with them in one scale
(dirl_cli/predicates/balance.py, `methods.edges.balanced_reward`): on a world that measures
its atoms' scales, only where their spans are MIXED_SCALES apart, with the rollouts that
measured them counted in each such edge's env steps, the edge keys of such targets marked,
and success judged by the target itself."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

from dirl_cli.core.errors import TrainingError
from dirl_cli.envs.abilities import SCALE_EPISODES, AtomScales, get
from dirl_cli.lifecycle.train import train
from dirl_cli.methods import edges
from dirl_cli.run.checkpoint import read_manifest
from dirl_cli.task.bind import bind_task
from dirl_cli.task.config import load_task

pytest.importorskip("gymnasium")

# the point mass in YAML atoms, its x speed x100 in a derived coordinate: `calm` spans
# about 25 times what `near` does under random actions, `still` about as far
WORLD = """\
kind: gymnasium
env_id: dirl_cli.examples.pointmass:PointMassEnv
kwargs: {size: 5.0, friction: 0.5, accel: 0.5}
observation:
  - {names: [x, y, vx, vy]}
derived:
  fast: 100 * vx
  slowish: 8 * vx
atoms:
  near: {params: [a, b], ball: {dims: [x, y], center: [a, b], radius: 0.5}}
  calm: {params: [v], box: {dims: [fast], low: [-v], high: [v]}}
  still: {params: [v], box: {dims: [slowish], low: [-v], high: [v]}}
"""


def _task(tmp_path, spec: str, train_: str = ""):
    (tmp_path / "envs").mkdir(exist_ok=True)
    (tmp_path / "envs" / "pm.yaml").write_text(WORLD)
    f = tmp_path / "t.yaml"
    f.write_text(textwrap.dedent(f"env: pm\nspec: {spec!r}\n{train_}"))
    return load_task(f)


def _edge_task(b, i: int = 0):
    edge = b.graph.edges[i]
    return edge, edges.edge_task(b, edge, b.sim.initial_states(8, np.random.default_rng(0)))


def test_mixed_atoms_are_put_in_one_scale_and_the_region_stays(tmp_path):
    b = bind_task(_task(tmp_path, "near(1, 0) & calm(20)"))
    edge, et = _edge_task(b)
    assert et.reach_reward is not None
    horizon = et.horizon
    assert et.probe_env_steps == SCALE_EPISODES * horizon  # no rollout ends early here
    from dirl_cli.envs.gym_abilities import ProbedScales

    seen, _ = ProbedScales(b.task.env).scale_rollouts(
        b.sim, horizon, np.random.default_rng([edges.SCALE_STREAM, b.task.seed])
    )
    rows = np.random.default_rng(3).uniform([-3, -3, -1, -1], [3, 3, 1, 1], size=(4000, 4))
    rows[:, 0] = np.linspace(0.4, 1.6, 4000)  # some rows inside the region
    raw, scaled = np.asarray(et.target(rows)), np.asarray(et.reach_reward(rows))
    assert ((raw > 0) == (scaled > 0)).all() and (raw > 0).any()
    assert (np.abs(scaled) <= np.abs(raw) + 1e-12).all()
    # calm's factor is near's span over calm's, measured on the kept rollouts
    near, calm = sorted(edges.atoms(b.graph.target(edge)), key=lambda a: a.name != "near")
    spans = {a: np.ptp(np.asarray(b.fns[a](seen))) for a in (near, calm)}
    assert spans[calm] >= 10 * spans[near]
    moving = np.array([[1.0, 0.0, 0.5, 0.0]])  # inside near, too fast for calm
    want = (20 - 50) * spans[near] / spans[calm]
    assert et.reach_reward(moving)[0] == pytest.approx(want)
    # a second edge task measures the same spans again, from the same stream
    _, again = _edge_task(b)
    assert again.probe_env_steps == et.probe_env_steps
    assert again.reach_reward(moving)[0] == et.reach_reward(moving)[0]


def test_atoms_in_one_scale_and_single_atoms_keep_the_plain_reward(tmp_path):
    for spec in ("near(1, 0) & still(0.5)", "near(1, 0)", "!calm(20)"):
        b = bind_task(_task(tmp_path, spec))
        _, et = _edge_task(b)
        assert et.reach_reward is None, spec
    b = bind_task(_task(tmp_path, "near(1, 0) & still(0.5)"))
    _, et = _edge_task(b)
    assert et.probe_env_steps > 0  # measured, found within MIXED_SCALES: the target's own value


def test_a_world_that_measures_no_scales_is_never_balanced(tmp_path):
    f = tmp_path / "r.yaml"
    f.write_text('env: rooms9\nspec: "reach(1, 0) & avoid(2, 0)"\n')
    b = bind_task(load_task(f))
    assert get(b, AtomScales) is None
    edge, et = _edge_task(b)
    assert not edges.may_balance(b, edge) and et.probe_env_steps == 0


def test_the_key_marks_a_target_that_may_be_balanced_and_its_streams_do_not(tmp_path, monkeypatch):
    def key(spec):
        b = bind_task(_task(tmp_path, spec))
        return edges.edge_key(b, b.graph.edges[0], [], "w")

    mixed = key("near(1, 0) & calm(20)")
    assert "balance_atoms" in mixed.inputs["train"]
    assert "balance_atoms" not in key("near(1, 0)").inputs["train"]
    monkeypatch.setattr(edges, "may_balance", lambda b, e: False)
    plain = key("near(1, 0) & calm(20)")
    assert plain.key != mixed.key and plain.stream == mixed.stream


def _train(task, run_dir):
    try:  # a tiny budget: whether a path is found does not matter here
        train(task, run_dir)
    except TrainingError:
        pass


def test_every_balanced_edge_counts_its_scale_rollouts_the_same_in_any_process(
    tmp_path, monkeypatch
):
    from dirl_cli.envs.gym_abilities import ProbedScales

    calls = []
    measure = ProbedScales.scale_rollouts

    def counted(self, sim, steps, rng):
        seen, n = measure(self, sim, steps, rng)
        calls.append(n)
        return seen, n

    monkeypatch.setattr(ProbedScales, "scale_rollouts", counted)
    spec = "(near(1, 0) & calm(20)); (near(1, 1) & calm(20))"
    task = _task(tmp_path, spec, "train: {episodes_per_edge: 48, estimate_episodes: 20}\n")
    _train(task, tmp_path / "a")
    m = read_manifest(tmp_path / "a")
    assert set(m.edges) == {"0-1", "1-2"} and len(calls) >= 2  # each try measures
    assert set(calls) == {SCALE_EPISODES * task.train.steps_per_edge}
    assert m.total_env_steps == sum(r.env_steps for r in m.edges.values())
    # the same edges again, each on a bound of its own (as in a worker process): the same
    # weights and env steps
    _train(task, tmp_path / "b")
    again = read_manifest(tmp_path / "b")
    for k, r in m.edges.items():
        assert (again.edges[k].weights_sha256, again.edges[k].env_steps) == (
            r.weights_sha256,
            r.env_steps,
        )
    monkeypatch.setattr(ProbedScales, "scale_rollouts", lambda self, sim, steps, rng: (
        measure(self, sim, steps, rng)[0], 0))  # fmt: skip
    _train(task, tmp_path / "c")  # the same rollouts, not counted: each edge counted them
    free = read_manifest(tmp_path / "c")
    for k, r in m.edges.items():
        assert free.edges[k].weights_sha256 == r.weights_sha256
        tries = 1 + len(r.retries or [])
        assert r.train_env_steps - free.edges[k].train_env_steps == calls[0] * tries


def test_the_violation_floor_of_a_balanced_reward_is_its_own_least_value(tmp_path):
    b = bind_task(_task(tmp_path, "near(1, 0) & calm(20)"))
    edge = b.graph.edges[0]
    reward, scale, _ = edges.balanced_reward(b, edge, b.task.train.steps_per_edge)
    assert scale is not None
    floor = edges.violation_floor(b, edge, None, scale)
    raw = edges.violation_floor(b, edge)
    assert floor > raw  # in the balanced reward's own units, not the widest atom's
    low, high = b.sim.obs_bounds
    rows = np.random.default_rng(0).uniform(low, high, size=(20000, len(low)))
    rows[:5] = [low, high, [low[0], high[1], low[2], high[3]], [1, 0, 0, 0], [1, 0, high[2], 0]]
    assert (np.asarray(reward(rows)) >= floor - 1e-9).all()
    assert np.asarray(reward(rows)).min() < 0.5 * floor  # and not far below what it reaches


def test_dirl_probe_says_what_training_does_with_mixed_atoms():
    from dirl_cli.views.probe import ProbeReport

    def note(balances: bool) -> str:
        rep = ProbeReport(
            world="w", episodes=1, steps=1, lengths=np.array([1]), names=["x"],
            seen_low=np.zeros(1), seen_high=np.ones(1), space_low=np.zeros(1),
            space_high=np.ones(1), mixed=[("a & b", [("a", 0.4), ("b", 40.0)])],
            balances=balances,
        )  # fmt: skip
        return next(line for line in rep.lines() if "note:" in line)

    assert "`dirl train` scales the atoms" in note(True)
    assert "swamps the others" in note(False) and "dirl train" not in note(False)


def test_two_workers_train_balanced_edges_as_one_does(tmp_path):
    spec = "((near(1, 0) & calm(20)) or (near(-1, 0) & calm(20))); near(0, 2)"
    task = _task(tmp_path, spec, "train: {episodes_per_edge: 48, estimate_episodes: 20}\n")

    def run(name, workers):
        try:
            train(task, tmp_path / name, workers=workers)
        except TrainingError:
            pass
        return read_manifest(tmp_path / name)

    one, two = run("w1", 1), run("w2", 2)
    assert len(one.edges) >= 2  # the two siblings at the start, trained in two processes
    digest = lambda m: {  # noqa: E731
        k: (r.successes, r.env_steps, r.train_env_steps, r.weights_sha256)
        for k, r in m.edges.items()
    }
    assert digest(two) == digest(one)
    assert two.total_env_steps == one.total_env_steps
