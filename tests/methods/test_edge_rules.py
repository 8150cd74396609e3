"""Unseen-task rules of DiRL edges: retries after giving up, the stop reason in the record,
empty subgoals found before training, and checked split advice."""

from __future__ import annotations

import contextlib
import json

import numpy as np
import pytest

from dirl_cli.core.errors import TrainingError
from dirl_cli.lifecycle.train import train
from dirl_cli.methods.edges import stop_reason
from dirl_cli.run.checkpoint import read_manifest
from dirl_cli.spec import parse_spec
from dirl_cli.task.config import load_task
from dirl_cli.task.regions import empty_regions
from tests.test_first_hour import run_cli

# an edge that gives up after 6 iterations unless it succeeds by then
QUICK_GIVEUP = "ars: {giveup_window: 3, giveup_gain: 1.0e+6, plateau_window: null}"


def _task(tmp_path, spec, env="rooms9", train_extra=""):
    f = tmp_path / "t.yaml"
    f.write_text(f"env: {env}\nspec: \"{spec}\"\ntrain: {{episodes_per_edge: 3000, estimate_episodes: 50, "
                 f"{train_extra}}}\n")  # fmt: skip
    return load_task(f)


def test_an_edge_that_gave_up_is_retried_first_on_the_budget_left_then_on_its_own(tmp_path):
    """The rule of a task that sets its step limit (every shipped task)."""
    # (2, 0) is 2 doors up: no rollout gets there in the first 2 iterations
    quick = "steps_per_edge: 21, ars: {giveup_window: 1, giveup_gain: 1.0e+6, plateau_window: null}"
    task = _task(tmp_path, "reach(2, 0)", train_extra=quick)
    with contextlib.suppress(TrainingError):  # whether a late retry passes is not the point:
        train(task, tmp_path / "run")  # the retries' records are what is checked
    m = read_manifest(tmp_path / "run")
    rec = m.edges["0-1"]
    assert [r["attempt"] for r in rec.retries] == [0, 1, 2]  # edge_retries: 3
    assert rec.retries[0]["stop"].startswith("gave up at iteration 2 of 50")
    assert rec.retries[1]["stop"].startswith("gave up at iteration 2 of 48")  # the rest
    assert rec.retries[2]["stop"].startswith("gave up at iteration 2 of 46")
    rows = [json.loads(x) for x in (tmp_path / "run" / rec.log).read_text().splitlines()]
    assert [r.get("attempt", 0) for r in rows] == [0] * 2 + [1] * 2 + [2] * 2 + [3] * len(rows[6:])
    assert rows[6]["iterations"] == 50  # the third retry has a whole budget of its own
    assert rec.train_env_steps == sum(r["env_steps"] for r in rec.retries) + rows[-1]["env_steps"]
    assert rec.stop


def test_with_route_horizons_every_retry_has_a_budget_and_a_larger_noise_of_its_own(tmp_path):
    """DiRL where each edge's horizon comes from its route (a task that does not set
    ``steps_per_edge``): no retry shares the first try's budget or noise."""
    from dirl_cli.methods.edges import shared_retries

    quick = "ars: {giveup_window: 1, giveup_gain: 1.0e+6, plateau_window: null}"
    task = _task(tmp_path, "reach(2, 0)", train_extra=quick)
    assert task.train.route_horizon and shared_retries(task) == 0
    with contextlib.suppress(TrainingError):
        train(task, tmp_path / "run")
    m = read_manifest(tmp_path / "run")
    rec = m.edges["0-1"]
    assert [r["attempt"] for r in rec.retries] == [0, 1, 2]
    assert all(r["stop"].startswith("gave up at iteration 2 of 50") for r in rec.retries)
    store_inputs = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert store_inputs["edges"]["0-1"]["store_key"] != ""
    from dirl_cli.algos.ars import ARSConfig
    from dirl_cli.methods.edges import RETRY_NOISE, retry_learner

    cfg = ARSConfig(noise=0.05)
    assert retry_learner(cfg, 0, 0) is cfg
    assert [retry_learner(cfg, k, 0).noise for k in (1, 2, 3)] == [
        0.05 * RETRY_NOISE**k for k in (1, 2, 3)
    ]


def test_a_later_retry_explores_with_a_larger_noise():
    from dirl_cli.algos.ars import ARSConfig
    from dirl_cli.methods.edges import RETRY_NOISE, retry_learner

    cfg = ARSConfig(noise=0.05)
    assert all(retry_learner(cfg, k) is cfg for k in (0, 1, 2))  # the shared budget
    assert retry_learner(cfg, 3).noise == 0.05 * RETRY_NOISE
    assert retry_learner(cfg, 4).noise == 0.05 * RETRY_NOISE**2
    assert retry_learner(cfg, 3).directions == cfg.directions


def test_a_first_try_frozen_in_a_doorway_is_saved_by_a_retry(tmp_path):
    """Seed 1 of the turn inside the avoided room: the first try's policy walks diagonally
    into the door (1, 0)-(1, 1), proposes a move the world rejects and repeats it to the end
    (gave up); the first retry, at twice the noise on a budget of its own, reaches the
    target (with the shared rule of a task that sets ``steps_per_edge`` the first two
    retries froze too and the third was needed: docs/benchmarks.md). At the paper's 30
    directions, top 15 (the rooms default; at the shipped tasks' 12 directions this seed's
    first try succeeds)."""
    f = tmp_path / "t.yaml"
    f.write_text('env: rooms9\nspec: "(reach(1, 1) ensuring avoid(1, 0))"\nseed: 1\n'
                 "train: {ars: {directions: 30, top: 15}}\n")  # fmt: skip
    m = train(load_task(f), tmp_path / "run")
    rec = m.edges["0-1"]
    assert [r["attempt"] for r in rec.retries] == [0]
    assert rec.retries[0]["stop"].startswith("gave up")
    assert rec.successes >= 495


def test_an_edge_no_route_reaches_is_not_trained(tmp_path):
    (tmp_path / "envs").mkdir()
    (tmp_path / "envs" / "shut.yaml").write_text(
        "kind: rooms\ngrid: [2, 2]\nblocked_doors: [[[0, 1], [1, 1]], [[1, 0], [1, 1]]]\n"
    )
    task = _task(tmp_path, "reach(1, 1)", env="shut", train_extra=QUICK_GIVEUP)
    with pytest.raises(TrainingError, match="unreachable: no route of open doors leads from room"):
        train(task, tmp_path / "run")
    rec = read_manifest(tmp_path / "run").edges["0-1"]
    assert rec.retries == [] and rec.iterations == 1 and rec.successes == 0
    assert (
        rec.stop == "not trained: no route through the safe set reaches the target within 21 steps"
    )


def test_without_retries_the_first_run_is_kept(tmp_path):
    task = _task(tmp_path, "reach(2, 0)", train_extra="edge_retries: 0, " + QUICK_GIVEUP)
    with pytest.raises(TrainingError, match="no path to a final vertex"):
        train(task, tmp_path / "run")
    rec = read_manifest(tmp_path / "run").edges["0-1"]
    assert rec.retries == [] and rec.iterations == 6 and rec.stop.startswith("gave up")


def test_stop_reasons_name_the_rule_and_iteration():
    from dirl_cli.algos.base import StopReason, StopRule

    cases = [
        ([{"iteration": 9, "gave_up": True}], 50, StopRule.GAVE_UP,
         "gave up at iteration 9 of 50 (no progress towards the target)"),
        ([{"iteration": 90, "plateaued": True, "success_rate": 0.9}], 500, StopRule.PLATEAU,
         "plateau at iteration 90 of 500 (training success 0.900)"),
        ([{"iteration": 12, "check_success": 1.0}], 500, StopRule.PASSED_CHECK,
         "passed the check at iteration 12 of 500 (1.000)"),
        ([{"iteration": 500}], 500, StopRule.BUDGET, "used its budget (500 iterations)"),
        ([], 500, StopRule.NO_ITERATIONS, "no iterations"),
    ]  # fmt: skip
    for log, iterations, rule, text in cases:
        assert stop_reason(log, iterations) == StopReason(rule, text)
        assert StopRule.of_words(text) is rule  # what a record without its rule says


def test_empty_subgoals_are_found_from_the_boxes(tmp_path):
    rep = empty_regions(_task(tmp_path, "reach(1, 0); reach(1, 0) & avoid(1, 0); reach(2, 0)"))
    assert [(r.vertex, r.text) for r in rep.empty] == [(2, "reach(1, 0) & avoid(1, 0)")]
    assert rep.blocks_every_path
    rep = empty_regions(_task(tmp_path, "(reach(0, 1) & reach(0, 2)) or reach(2, 0)"))
    assert [r.text for r in rep.empty] == [
        "reach(0, 1) & reach(0, 2)"
    ] and not rep.blocks_every_path
    # boxes that touch only on a boundary, and a box inside a room's avoid-free part, are fine
    assert (
        empty_regions(
            _task(tmp_path, "reach(1, 0) & avoid(1, 1); reach(2, 0) | !reach(2, 0)")
        ).empty
        == []
    )


def test_check_and_train_report_empty_subgoals(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bad.yaml").write_text(
        'env: rooms9\nspec: "reach(1, 0); reach(1, 0) & avoid(1, 0)"\n'
    )
    (tmp_path / "warn.yaml").write_text(
        'env: rooms9\nspec: "(reach(0, 1) & reach(0, 2)) or reach(1, 0)"\n'
    )
    code, out, err = run_cli(["check", "bad.yaml", "warn.yaml"], capsys)
    assert code == 1
    assert "error: bad.yaml: subgoal u2: no state satisfies `reach(1, 0) & avoid(1, 0)`" in err
    assert "warning: warn.yaml: subgoal u1: no state satisfies `reach(0, 1) & reach(0, 2)`" in err
    assert "ok warn.yaml" in out
    code, _, err = run_cli(["train", "bad.yaml", "--out", "r"], capsys)
    assert code == 1 and "the task cannot succeed" in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()


def test_split_advice_never_puts_a_subgoal_in_a_forbidden_box(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "obst.yaml").write_text(
        'env: rooms9\nspec: "reach(2, 0) ensuring avoid(1, 0)"\ntrain: {steps_per_edge: 5}\n'
    )
    code, _, err = run_cli(
        ["train", "obst.yaml", "--out", "r", "-q", "--episodes-per-edge", "600"], capsys
    )
    # refused before any training, with the horizon that reaches it (22 route steps x 1.3)
    assert code == 1 and "cannot succeed" in err and "29 steps would reach it" in err
    assert not (tmp_path / "r").exists()
    assert "reach(1, 0); reach(2, 0)" not in err  # (1, 0)'s centre box is the obstacle


def test_split_subgoals_are_safe_rooms_on_the_route_with_every_leg_in_reach(tmp_path):
    from dirl_cli.envs.rooms.reach import RoomsRoutes, box_points
    from dirl_cli.envs.rooms.sim import RoomsWorld
    from dirl_cli.methods.edges import edge_ground
    from dirl_cli.task.bind import bind_task, task_graph

    b = bind_task(_task(tmp_path, "reach(0, 2) ensuring avoid(0, 1)", env="rooms16-open"))
    routes, world = RoomsRoutes(RoomsWorld(b.task.env)), RoomsWorld(b.task.env)
    start = box_points(world, (0, 0))
    target, safe = edge_ground(b, b.graph.edges[0])
    assert routes.waypoints(target, safe, start, 21) == []  # round the box: one leg
    assert routes.waypoints(target, safe, start, 5) is None  # the only room between is avoided
    # the 6-door way of 9 rooms, (0, 2) -> (2, 2): legs of two doors, through safe rooms
    b = bind_task(_task(tmp_path, "reach(2, 2) ensuring avoid(1, 0)"))
    routes, world = RoomsRoutes(RoomsWorld(b.task.env)), RoomsWorld(b.task.env)
    target, safe = edge_ground(b, task_graph(b.task).edges[0])  # the spec's edge (the bound
    start = box_points(world, (0, 2))  # graph has it split into legs through these waypoints)
    way = routes.waypoints(target, safe, start, 21)
    assert way == ["reach(0, 0)", "reach(1, 1)"]
    legs = [start, box_points(world, (0, 0)), box_points(world, (1, 1))]
    from dirl_cli.envs.rooms.predicates import reach

    goals = [reach(parse_spec(w).pred.args, b.task.env) for w in way] + [target]
    for here, goal in zip(legs, goals, strict=True):
        assert routes.route_steps(goal, safe, here).max() <= 1.1 * 21


def test_a_run_that_finds_a_path_retries_nothing(tmp_path):
    # (0, 1) is one door away and solved at once; the far (2, 0) gives up and is not needed
    task = _task(tmp_path, "reach(2, 0) or reach(0, 1)", train_extra=QUICK_GIVEUP)
    m = train(task, tmp_path / "run")
    assert m.path == [0, 2]
    assert m.edges["0-1"].stop.startswith("gave up") and m.edges["0-1"].retries == []


def test_quiet_failure_says_the_edge_was_retried(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "q.yaml").write_text(
        "env: rooms9\nspec: reach(2, 0)\ntrain: {episodes_per_edge: 3000, estimate_episodes: 50, "
        "ars: {giveup_window: 1, giveup_gain: 1.0e+6, plateau_window: null}}\n"
    )
    code, _, err = run_cli(["train", "q.yaml", "--out", "r", "-q", "--no-store"], capsys)
    assert code == 1
    assert "0-1 (p = 0.000, 0/50; tried 4 times" in err.splitlines()[0]


def test_a_doorway_is_named_as_a_doorway():
    from dirl_cli.envs.rooms.advice import place
    from dirl_cli.envs.rooms.sim import RoomsWorld
    from dirl_cli.task.config import load_env_file
    from tests.test_first_hour import ROOT

    world = RoomsWorld(load_env_file(ROOT / "envs" / "rooms9.yaml"))
    assert place(world, np.array([14.4, 8.85])) == "the doorway (1, 0)-(1, 1)"
    assert place(world, np.array([4.0, 4.0])) == "room (0, 0)"


def test_every_learner_that_gives_up_is_retried_and_its_rule_recorded(tmp_path, monkeypatch):
    """A learner with no `directions` (its settings say what an iteration spends) is retried
    as ARS is; the record says which rule stopped it, beside the words."""
    from dirl_cli.algos.base import StopRule
    from dirl_cli.core.registry import LEARNERS
    from tests.algos import quitter

    monkeypatch.setitem(LEARNERS, "quitter", quitter.ENTRY)
    task = _task(tmp_path, "reach(2, 0)", train_extra="algo: quitter, episodes_per_edge: 100, "
                 "steps_per_edge: 21, estimate_episodes: 10, quitter: {lockstep: 10, patience: 3}")  # fmt: skip
    with contextlib.suppress(TrainingError):  # whether a late retry passes is not the point:
        train(task, tmp_path / "run")  # the retries' records are what is checked
    rec = read_manifest(tmp_path / "run").edges["0-1"]
    assert [r["attempt"] for r in rec.retries] == [0, 1, 2]  # edge_retries: 3
    assert rec.retries[0]["stop"] == "gave up at iteration 3 of 10 (no progress towards the target)"
    assert rec.retries[1]["stop"] == "gave up at iteration 3 of 7 (no progress towards the target)"
    assert rec.retries[2]["stop"] == "gave up at iteration 3 of 4 (no progress towards the target)"
    assert rec.stop_rule == StopRule.GAVE_UP.value and StopRule.of_record(rec) is StopRule.GAVE_UP


def test_every_learner_declares_its_policy_and_iteration_unit():
    from dirl_cli.algos.base import IterationUnit
    from dirl_cli.core.registry import LEARNERS

    for name, entry in LEARNERS.items():
        cfg = entry.config_class()()
        assert isinstance(cfg, IterationUnit) and cfg.episodes_per_iteration() > 0, name
        assert callable(entry.policy_class().from_state), name
