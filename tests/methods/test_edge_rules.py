"""Unseen-task rules of DiRL edges: retries after giving up, the stop reason in the record,
empty subgoals found before training, and checked split advice."""

from __future__ import annotations

import json

import numpy as np

from dirl_cli.checkpoint import read_manifest
from dirl_cli.config import load_task
from dirl_cli.methods.edges import stop_reason
from dirl_cli.regions import empty_regions
from dirl_cli.train import train
from tests.test_first_hour import run_cli

# an edge that gives up after 6 iterations unless it succeeds by then
QUICK_GIVEUP = "ars: {giveup_window: 3, giveup_gain: 1.0e+6, plateau_window: null}"


def _task(tmp_path, spec, env="rooms9", train_extra=""):
    f = tmp_path / "t.yaml"
    f.write_text(f"env: {env}\nspec: \"{spec}\"\ntrain: {{episodes_per_edge: 3000, estimate_episodes: 50, "
                 f"{train_extra}}}\n")  # fmt: skip
    return load_task(f)


def test_an_edge_that_gave_up_is_retried_with_a_fresh_seed_and_the_budget_left(tmp_path):
    # (2, 0) is 2 doors up: no rollout gets there in the first 6 iterations
    task = _task(tmp_path, "reach(2, 0)", train_extra=QUICK_GIVEUP)
    try:
        train(task, tmp_path / "run")
    except Exception:
        pass  # the edge may well fail: the retries are what is checked
    m = read_manifest(tmp_path / "run")
    rec = m.edges["0-1"]
    assert [r["attempt"] for r in rec.retries] == [0, 1]  # edge_retries: 2
    assert rec.retries[0]["stop"].startswith("gave up at iteration 6 of 50")
    assert rec.retries[1]["stop"].startswith("gave up at iteration 6 of 44")  # the rest
    rows = [json.loads(x) for x in (tmp_path / "run" / rec.log).read_text().splitlines()]
    assert [r.get("attempt", 0) for r in rows] == [0] * 6 + [1] * 6 + [2] * len(rows[12:])
    assert rows[12]["iterations"] == 50 - 12  # the third run has the budget left
    assert rec.train_env_steps == sum(r["env_steps"] for r in rec.retries) + rows[-1]["env_steps"]
    assert rec.stop


def test_an_edge_no_route_reaches_is_not_trained(tmp_path):
    (tmp_path / "envs").mkdir()
    (tmp_path / "envs" / "shut.yaml").write_text(
        "kind: rooms\ngrid: [2, 2]\nblocked_doors: [[[0, 1], [1, 1]], [[1, 0], [1, 1]]]\n"
    )
    task = _task(tmp_path, "reach(1, 1)", env="shut", train_extra=QUICK_GIVEUP)
    try:
        train(task, tmp_path / "run")
    except Exception:
        pass
    rec = read_manifest(tmp_path / "run").edges["0-1"]
    assert rec.retries == [] and rec.iterations == 1 and rec.successes == 0
    assert (
        rec.stop == "not trained: no route through the safe set reaches the target within 21 steps"
    )


def test_without_retries_the_first_run_is_kept(tmp_path):
    task = _task(tmp_path, "reach(2, 0)", train_extra="edge_retries: 0, " + QUICK_GIVEUP)
    try:
        train(task, tmp_path / "run")
    except Exception:
        pass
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
    assert code == 1 and "never succeeded" in err
    assert "reach(1, 0); reach(2, 0)" not in err  # (1, 0)'s centre box is the obstacle


def test_checked_split_picks_a_safe_room_on_a_shortest_route(tmp_path):
    from dirl_cli.bind import bind_task
    from dirl_cli.envs.rooms.advice import _checked_split
    from dirl_cli.envs.rooms.sim import RoomsWorld

    b = bind_task(_task(tmp_path, "reach(0, 2) ensuring avoid(0, 1)", env="rooms16-open"))
    world = RoomsWorld(b.task.env)
    edge = b.graph.edges[0]
    assert _checked_split(world, b, edge, {(0, 0)}, (0, 2)) is None  # the only way is (0, 1)
    b = bind_task(_task(tmp_path, "reach(2, 2) ensuring avoid(1, 1)", env="rooms16-open"))
    mid, route = _checked_split(world, b, b.graph.edges[0], {(0, 0)}, (2, 2))
    assert mid != (1, 1) and mid in route and len(route) == 5
    lo, hi = world.centre_box(mid)
    assert np.all(hi > lo)


def test_a_run_that_finds_a_path_retries_nothing(tmp_path):
    # (0, 1) is one door away and solved at once; the far (2, 0) gives up and is not needed
    task = _task(tmp_path, "reach(2, 0) or reach(0, 1)", train_extra=QUICK_GIVEUP)
    m = train(task, tmp_path / "run")
    assert m.path == [0, 2]
    assert m.edges["0-1"].stop.startswith("gave up") and m.edges["0-1"].retries == []


def test_every_learner_that_gives_up_is_retried_and_its_rule_recorded(tmp_path, monkeypatch):
    """A learner with no `directions` (its settings say what an iteration spends) is retried
    as ARS is; the record says which rule stopped it, beside the words."""
    from dirl_cli.algos.base import StopRule
    from dirl_cli.registry import LEARNERS
    from tests.algos import quitter

    monkeypatch.setitem(LEARNERS, "quitter", quitter.ENTRY)
    task = _task(tmp_path, "reach(2, 0)", train_extra="algo: quitter, episodes_per_edge: 100, "
                 "estimate_episodes: 10, quitter: {lockstep: 10, patience: 3}")  # fmt: skip
    try:
        train(task, tmp_path / "run")
    except Exception:
        pass  # the edge fails: the retries are what is checked
    rec = read_manifest(tmp_path / "run").edges["0-1"]
    assert [r["attempt"] for r in rec.retries] == [0, 1]  # edge_retries: 2
    assert rec.retries[0]["stop"] == "gave up at iteration 3 of 10 (no progress towards the target)"
    assert rec.retries[1]["stop"] == "gave up at iteration 3 of 7 (no progress towards the target)"
    assert rec.stop_rule == StopRule.GAVE_UP.value and StopRule.of_record(rec) is StopRule.GAVE_UP


def test_every_learner_declares_its_policy_and_iteration_unit():
    from dirl_cli.algos.base import IterationUnit
    from dirl_cli.registry import LEARNERS

    for name, entry in LEARNERS.items():
        cfg = entry.config_class()()
        assert isinstance(cfg, IterationUnit) and cfg.episodes_per_iteration() > 0, name
        assert callable(entry.policy_class().from_state), name
