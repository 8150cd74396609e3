"""The retry of a weak path edge (``train.path_target``, issue 27: an edge stopped below what
the path needs, with budget left, is not done): which edge the rule picks, the better try
kept, and a DiRL run that records the retry, uses its best try and trains again the edges
that started from the replaced policy's states."""

from __future__ import annotations

import dataclasses
import json
from types import SimpleNamespace

import numpy as np
import pytest

from dirl_cli.lifecycle.train import train
from dirl_cli.methods.edges import (
    TD3_RETRY_EPISODES,
    TrainedEdge,
    better_try,
    path_share,
    weak_path_edge,
    weak_retry_budget,
)
from dirl_cli.run.checkpoint import read_manifest
from dirl_cli.run.record import EdgeRecord
from dirl_cli.task.bind import bind_task
from dirl_cli.task.config import load_task


def _bound(tmp_path, train_extra: str = ""):
    f = tmp_path / "t.yaml"
    f.write_text('env: rooms9\nspec: "reach(1, 0); reach(2, 0)"\n'
                 f"train: {{episodes_per_edge: 3000, steps_per_edge: 21{train_extra}}}\n")  # fmt: skip
    task = load_task(f)
    return SimpleNamespace(task=task, sim=bind_task(task).sim)


# rooms has continuous actions: a weak path edge's retry learns with TD3, on its capped budget
RETRY = min(3000, TD3_RETRY_EPISODES)


def _rec(key: str, successes: int, stop_rule: str, retries: int = 0, episodes: int = 500):
    src, dst = (int(x) for x in key.split("-"))
    return EdgeRecord(
        status="done", src=src, dst=dst, estimate=successes / episodes, successes=successes,
        episodes=episodes, ci95=[0.0, 1.0], env_steps=1000, weights="w", weights_sha256="",
        states="s", states_sha256="", architecture={}, start_path=[], stop=stop_rule,
        stop_rule=stop_rule, iterations=10,
        retries=[{"attempt": i, "stop": "used its budget", "iterations": 1, "env_steps": 10}
                 for i in range(retries)],
    )  # fmt: skip


def test_the_share_of_a_path_target():
    assert path_share(0.95, 1) == 0.95
    assert path_share(0.95, 2) == pytest.approx(0.95**0.5)
    assert path_share(0.95, 0) == 0.95


def test_a_weak_path_edge_stopped_short_is_retried_on_a_budget_of_its_own(tmp_path):
    b = _bound(tmp_path)
    recs = {"0-1": _rec("0-1", 499, "passed the check"), "1-2": _rec("1-2", 284, "used its budget")}
    assert weak_path_edge(b, recs, ["0-1", "1-2"]) == ("1-2", RETRY)
    for rule in ("plateau", "gave up"):  # every rule that stops a learner short
        recs["1-2"] = _rec("1-2", 284, rule)
        assert weak_path_edge(b, recs, ["0-1", "1-2"]) == ("1-2", RETRY)


def test_a_path_that_reaches_its_target_retries_nothing(tmp_path):
    b = _bound(tmp_path)
    recs = {
        "0-1": _rec("0-1", 499, "used its budget"),
        "1-2": _rec("1-2", 490, "used its budget"),  # 0.998 x 0.98 >= 0.95
        "0-2": _rec("0-2", 100, "used its budget"),  # weak, but not on the path
    }
    assert weak_path_edge(b, recs, ["0-1", "1-2"]) is None
    # the same weak edge on the path is retried; off it, a weak edge never is
    assert weak_path_edge(b, recs, ["0-2"]) == ("0-2", RETRY)
    recs["1-2"] = _rec("1-2", 400, "used its budget")
    assert weak_path_edge(b, recs, ["0-1", "1-2"]) == ("1-2", RETRY)


def test_only_an_edge_below_its_share_whose_learner_stopped_short_is_retried(tmp_path):
    b = _bound(tmp_path)
    # 0.96 x 0.96 < 0.95, both below the share 0.975: the first is retried (the second's
    # start states depend on it)
    recs = {"0-1": _rec("0-1", 480, "used its budget"), "1-2": _rec("1-2", 480, "plateau")}
    assert weak_path_edge(b, recs, ["0-1", "1-2"]) == ("0-1", RETRY)
    # the first passed the learner's own check: the second is the one retried
    recs["0-1"] = _rec("0-1", 480, "passed the check")
    assert weak_path_edge(b, recs, ["0-1", "1-2"]) == ("1-2", RETRY)
    # above its share (0.99 >= 0.975) but on a path below the target: not this edge
    recs = {"0-1": _rec("0-1", 495, "used its budget"), "1-2": _rec("1-2", 400, "passed the check")}
    assert weak_path_edge(b, recs, ["0-1", "1-2"]) is None
    for rule in ("not trained", "no iterations", "passed the check"):
        assert weak_retry_budget(b, _rec("1-2", 284, rule), 0.97) == 0
    assert weak_retry_budget(b, _rec("1-2", 0, "gave up"), 0.97) == 0  # the given-up rule's


def test_the_rule_respects_edge_retries_and_a_target_of_zero(tmp_path):
    recs = {"0-1": _rec("0-1", 284, "used its budget", retries=3)}
    assert weak_path_edge(_bound(tmp_path), recs, ["0-1"]) is None  # edge_retries: 3 spent
    recs = {"0-1": _rec("0-1", 284, "used its budget", retries=2)}
    assert weak_path_edge(_bound(tmp_path), recs, ["0-1"]) == ("0-1", RETRY)
    assert weak_path_edge(_bound(tmp_path, ", edge_retries: 0"), recs, ["0-1"]) is None
    assert weak_path_edge(_bound(tmp_path, ", path_target: 0"), recs, ["0-1"]) is None
    assert weak_path_edge(_bound(tmp_path, ", path_target: 0.2"), recs, ["0-1"]) is None


def test_an_edge_whose_latest_retry_lost_is_not_retried_again(tmp_path):
    b = _bound(tmp_path)
    # tries 0 and 1: the retry (1) lost, the first try is kept; the next weak edge is asked
    lost = _rec("0-1", 284, "used its budget", retries=1)
    lost.retries[0]["attempt"] = 1
    assert weak_retry_budget(b, lost, 0.97) == 0
    recs = {"0-1": lost, "1-2": _rec("1-2", 284, "plateau")}
    assert weak_path_edge(b, recs, ["0-1", "1-2"]) == ("1-2", RETRY)
    # the retry (1) won, the first try (0) is in `retries`: it may be retried again
    won = _rec("0-1", 284, "used its budget", retries=1)
    assert weak_retry_budget(b, won, 0.97) == RETRY
    # a given-up try, then a try kept by the given-up rule's retry: as won
    gave_up = _rec("0-1", 284, "used its budget", retries=1)
    gave_up.retries[0]["stop"] = "gave up"
    assert weak_retry_budget(b, gave_up, 0.97) == RETRY


def _out(successes: int, rows: int, steps: int, stop: str = "used its budget (5 iterations)"):
    from dirl_cli.algos.base import StopRule

    return TrainedEdge(
        policy=f"policy {successes}", train_env_steps=steps, successes=successes,
        estimate_env_steps=100, states=np.zeros((successes, 2)), log=[{"attempt": 1}] * rows,
        wall_s=1.0, stop=stop, stop_rule=StopRule.of_words(stop), horizon=21,
    )  # fmt: skip


def test_the_better_try_is_kept_and_every_try_is_recorded():
    old = dataclasses.replace(_rec("0-1", 41, "used its budget"), estimate_env_steps=100,
                              iterations=5, env_steps=1100, wall_s=2.0)  # fmt: skip
    old_log = [{"iteration": i} for i in range(5)]
    won, new = better_try(old, old_log, _out(50, 7, 3000), "old policy", np.zeros((41, 2)))
    assert new and won.policy == "policy 50" and won.successes == 50 and len(won.states) == 50
    assert won.retries == [{"attempt": 0, "stop": "used its budget", "iterations": 5,
                            "env_steps": 1100, "successes": 41}]  # fmt: skip
    assert won.train_env_steps + won.estimate_env_steps == 1100 + 3100
    assert len(won.log) == 12 and won.stop.startswith("used its budget (5")
    lost, new = better_try(old, old_log, _out(30, 7, 3000), "old policy", np.zeros((41, 2)))
    assert not new and lost.policy == "old policy" and lost.successes == 41
    assert lost.estimate_env_steps == 100 and lost.stop == "used its budget"
    assert lost.retries == [{"attempt": 1, "stop": "used its budget (5 iterations)",
                             "iterations": 7, "env_steps": 3100, "successes": 30}]  # fmt: skip
    assert lost.train_env_steps + lost.estimate_env_steps == 1100 + 3100
    # a third try after the first was kept: the kept try is attempt 0, the others in order
    rec = dataclasses.replace(old, retries=lost.retries, iterations=12, env_steps=4200)
    third, new = better_try(rec, old_log * 2, _out(45, 3, 500), "old policy", np.zeros((41, 2)))
    assert new and [r["attempt"] for r in third.retries] == [0, 1]
    assert third.retries[0] == {"attempt": 0, "stop": "used its budget", "iterations": 5,
                                "env_steps": 1100, "successes": 41}  # fmt: skip


def _task(tmp_path, budget: int = 300, target: str = ""):
    f = tmp_path / "t.yaml"
    # tiny budgets: the first edge's first try reaches (1, 0) on 41 of 50 estimate rollouts
    # (its budget spent), its own-budget retry (TD3) on 50
    f.write_text('env: rooms9\nspec: "reach(1, 0); reach(2, 0)"\n'
                 f"train: {{episodes_per_edge: {budget}, estimate_episodes: 50, steps_per_edge: 21, "
                 f"{target}ars: {{giveup_window: null, plateau_window: null, stop_success: null}}}}\n")  # fmt: skip
    return load_task(f)


def test_a_run_retries_its_weak_path_edge_keeps_the_better_try_and_retrains_after_it(tmp_path):
    m = train(_task(tmp_path), tmp_path / "run")
    first, second = m.edges["0-1"], m.edges["1-2"]
    assert first.retries == [{"attempt": 0, "stop": "used its budget (5 iterations)",
                              "iterations": 5, "env_steps": 7071, "successes": 41}]  # fmt: skip
    # the retry learns with TD3 (rooms has continuous actions) and passes its check
    assert first.successes == 50 and first.stop.startswith("passed the check at iteration")
    rows = [json.loads(x) for x in (tmp_path / "run" / first.log).read_text().splitlines()]
    assert [r.get("attempt", 0) for r in rows[:5]] == [0] * 5
    assert rows[5:] and all(r["attempt"] == 1 and "gradient_steps" in r for r in rows[5:])
    # the second edge was trained from the first try's states, then again from the kept one's
    gone = m.method_data["superseded"]
    assert [g["edge"] for g in gone] == ["1-2"] and second.done and second.retries == []
    assert m.total_env_steps == sum(r.env_steps for r in m.edges.values()) + gone[0]["env_steps"]
    assert m.path_edges == ["0-1", "1-2"] and m.path_lower_bound == 1.0
    # the first try is the run without the rule: same key, same weights
    plain = train(_task(tmp_path, target="path_target: 0, "), tmp_path / "plain")
    assert plain.edges["0-1"].successes == 41 and plain.edges["0-1"].retries == []
    assert "superseded" not in plain.method_data
    assert first.retries[0]["env_steps"] == plain.edges["0-1"].env_steps
    assert first.store_key not in (plain.edges["0-1"].store_key, "")


def test_a_run_cut_after_the_retry_resumes_to_the_uninterrupted_run(tmp_path):
    """Cut when the retry is saved and the edge after it is superseded: the resume reads the
    retry's record under its key and trains the superseded edge again."""
    from tests.conftest import StopAfter

    whole = train(_task(tmp_path), tmp_path / "whole")
    with pytest.raises(KeyboardInterrupt):  # 0-1, 1-2, then the retry of 0-1
        train(_task(tmp_path), tmp_path / "cut", callback=StopAfter(3, "on_edge_end"))
    cut = read_manifest(tmp_path / "cut")
    assert cut.edges["1-2"].status == "superseded" and cut.edges["0-1"].successes == 50
    m = train(run_dir=tmp_path / "cut", resume=True)
    for k, r in whole.edges.items():
        assert m.edges[k].to_json() | {"wall_s": 0} == r.to_json() | {"wall_s": 0}, k
    assert m.total_env_steps == whole.total_env_steps
    assert m.method_data["superseded"] == whole.method_data["superseded"]


def test_a_step_limit_from_replaced_states_is_worked_out_again(tmp_path, monkeypatch):
    """With route horizons (no ``steps_per_edge``) an edge's step limit comes from its start
    states: after the retry the edge after it takes its limit from the kept try's states,
    in the whole run as in a run cut after the retry and resumed."""
    import dirl_cli.methods.dirl as dirl_method
    from tests.conftest import StopAfter

    plain = dirl_method.edge_horizon

    def by_states(b, edge, states):  # a limit that tells the start states apart
        extra = int(np.abs(states).sum() * 1000) % 3 if edge.src == 1 else 0
        return plain(b, edge, states) + extra

    monkeypatch.setattr(dirl_method, "edge_horizon", by_states)
    f = tmp_path / "t.yaml"
    f.write_text('env: rooms9\nspec: "reach(1, 0); reach(2, 0)"\n'
                 "train: {episodes_per_edge: 300, estimate_episodes: 50, "
                 "ars: {giveup_window: null, plateau_window: null, stop_success: null}}\n")  # fmt: skip
    assert load_task(f).train.route_horizon
    whole = train(load_task(f), tmp_path / "whole")
    assert [g["edge"] for g in whole.method_data["superseded"]] == ["1-2"]
    with pytest.raises(KeyboardInterrupt):
        train(load_task(f), tmp_path / "cut", callback=StopAfter(3, "on_edge_end"))
    m = train(run_dir=tmp_path / "cut", resume=True)
    for k, r in whole.edges.items():
        assert m.edges[k].to_json() | {"wall_s": 0} == r.to_json() | {"wall_s": 0}, k


def test_a_run_whose_path_reaches_its_target_is_the_run_without_the_rule(tmp_path):
    ran = train(_task(tmp_path, budget=600), tmp_path / "run")
    plain = train(_task(tmp_path, budget=600, target="path_target: 0, "), tmp_path / "plain")
    assert ran.path_lower_bound >= 0.95 and "superseded" not in ran.method_data
    for k, r in ran.edges.items():
        assert r.retries == [] and r.store_key == plain.edges[k].store_key
        assert (r.successes, r.env_steps) == (plain.edges[k].successes, plain.edges[k].env_steps)
    assert ran.total_env_steps == plain.total_env_steps


def test_an_edge_whose_earlier_try_is_kept_has_its_curve_in_the_order_of_its_tries():
    from dirl_cli.run.callbacks import edge_log_steps

    # try 0 (kept, 1100 env steps with its estimate), then try 1 (3100), not kept
    rec = dataclasses.replace(_rec("0-1", 41, "used its budget"), env_steps=4200, retries=[
        {"attempt": 1, "stop": "used its budget", "iterations": 2, "env_steps": 3100,
         "successes": 30}])  # fmt: skip
    log = [{"env_steps": 500}, {"env_steps": 1000}, {"env_steps": 1500, "attempt": 1},
           {"env_steps": 3000, "attempt": 1}]  # fmt: skip
    assert edge_log_steps(rec, log) == [500, 1000, 2600, 4100]
    # tries in order (the given-up rule's, or a retry that was kept): as before
    rec.retries = [{"attempt": 0, "stop": "gave up", "iterations": 2, "env_steps": 1100}]
    assert edge_log_steps(rec, log) == [500, 1000, 2600, 4100]


def test_a_weak_edge_retried_with_workers_is_the_run_of_one_worker(tmp_path):
    """The superseded sibling edges out of the retried edge's target are trained again in
    worker processes; the records are those of ``--workers 1``."""
    f = tmp_path / "w.yaml"
    f.write_text(_task(tmp_path).text.replace('"reach(1, 0); reach(2, 0)"',
                                              '"reach(1, 0); (reach(2, 0) or reach(0, 1))"'))  # fmt: skip
    one = train(load_task(f), tmp_path / "one")
    two = train(load_task(f), tmp_path / "two", workers=2)
    assert [g["edge"] for g in one.method_data["superseded"]] == ["1-2", "1-3"]
    assert one.method_data == two.method_data and one.total_env_steps == two.total_env_steps
    for k, r in one.edges.items():
        assert (r.weights_sha256, r.states_sha256) == (two.edges[k].weights_sha256,
                                                      two.edges[k].states_sha256), k  # fmt: skip


def test_the_progress_counts_a_superseded_edge_trained_again_whole():
    """``dirl train``'s running count of env steps: a retry adds what it spent beyond the
    tries before it; a superseded edge trained again from new states (a fresh record, no
    tries) adds all of its steps, whatever tries the record it replaces had."""
    from dirl_cli.cli.progress import TrainProgress

    edge = SimpleNamespace(key="1-2", src=1, dst=2)
    shown = TrainProgress(quiet=True)
    first = dataclasses.replace(_rec("1-2", 0, "gave up"), env_steps=1000, store_key="k1")
    retry = dataclasses.replace(_rec("1-2", 40, "used its budget", retries=1),
                                env_steps=3500, store_key="k2")  # fmt: skip
    again = dataclasses.replace(_rec("1-2", 45, "used its budget"), env_steps=5000, store_key="k3")
    for rec, total in ((first, 1000), (retry, 3500), (again, 8500)):
        shown.on_edge_end(edge, rec)
        assert shown.steps == total
