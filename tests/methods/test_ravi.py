"""R-avi: refusals, value iteration, a tiny run on 9-rooms phi2 with eval and exact resume."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from dirl_cli.core.errors import TrainingError
from dirl_cli.lifecycle.train import override, train
from dirl_cli.methods.ravi import SampledRegions, value_iteration
from dirl_cli.run.callbacks import TrainCallback
from dirl_cli.task.bind import bind_task
from dirl_cli.task.config import load_task
from tests.conftest import dirl, evaluate_run, tiny_task

ROOT = Path(__file__).resolve().parents[2]
PHI2 = ROOT / "specs" / "rooms9" / "phi2.yaml"
TINY = {"outer_iterations": 2, "option_episodes": 120, "smdp_rollouts": 10,
        "sample_rollouts": 20, "region_samples": 50, "eval_episodes": 10}  # fmt: skip


def test_refuses_overlapping_regions(tmp_path):
    out = dirl("train", ROOT / "specs" / "rooms9" / "phi1.yaml", "--method", "ravi",
               "--out", tmp_path / "run")  # fmt: skip
    assert out.returncode == 1
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "disjoint subgoal regions" in lines[0]
    assert "u0 (the start distribution) and u2 (reach(0, 0)) overlap" in lines[0]
    assert not (tmp_path / "run").exists()  # refused before anything was saved: no folder


def test_a_sweep_job_it_refuses_is_a_refused_row(tmp_path):
    from dirl_cli.sweep.jobs import is_finished, plan_jobs, run_job

    (job,) = plan_jobs([ROOT / "specs" / "rooms9" / "phi1.yaml"], [0], tmp_path, methods=["ravi"])
    row = run_job(job)
    assert row["status"] == "refused" and "disjoint subgoal regions" in row["error"]
    assert is_finished(job) and not Path(job.run_dir).exists()


def test_refuses_an_env_without_a_region_sampler(monkeypatch):
    from dirl_cli.envs.registry import ENV_KINDS

    bound = bind_task(load_task(PHI2))
    # a world whose kind declares no RegionSampling
    monkeypatch.delitem(ENV_KINDS[bound.task.env.kind].abilities, "RegionSampling")
    with pytest.raises(TrainingError, match="cannot do \\(only worlds that declare RegionSampling"):
        SampledRegions(bound)


def test_region_samples_lie_in_their_region():
    bound = bind_task(load_task(PHI2))
    regions = SampledRegions(bound)
    rng = np.random.default_rng(0)
    for v in bound.graph.vertices:
        s = regions.sample(v.id, 100, rng)
        assert s.shape == (100, 2) and regions.contains(v.id, s).all()
    regions.check_disjoint(rng)  # phi2's regions are three different rooms
    bound.close()


def test_value_iteration_takes_the_better_edge():
    g = bind_task(load_task(PHI2)).graph
    p = {"0-1": 0.3, "0-2": 0.6}
    r = {k: 10 * v for k, v in p.items()}
    v, best = value_iteration(g, p, r, 10)
    assert best[0].key == "0-2" and v[0] == pytest.approx(6.0)


def test_trains_saves_evaluates_and_exports(tmp_path):
    m = train(tiny_task("ravi", TINY), tmp_path / "run")
    assert m.status == "complete" and m.path and m.path[0] == 0 and m.path[-1] in (1, 2)
    rows = [json.loads(x) for x in (tmp_path / "run" / "curve.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in rows] == [1, 2]
    assert all(0 <= r["success"] <= r["reach_final"] + 1e-12 <= 1 for r in rows)
    # counted: both rounds' ARS and SMDP rollouts (the records hold the last round) + sampling
    assert rows[-1]["env_steps"] == m.total_env_steps
    assert m.total_env_steps > rows[0]["env_steps"] + sum(r.env_steps for r in m.edges.values())
    res = evaluate_run(tmp_path / "run", 30, seed=0)
    assert res.episodes == 30
    out = dirl("export", tmp_path / "run", "--verify", "4")
    assert out.returncode == 0, out.stderr


class _StopAfterFirstRound(TrainCallback):
    def on_curve(self, row):
        self.row = row

    def on_checkpoint(self, manifest):
        if "ravi_state" in manifest.method_data and manifest.status == "running":
            raise KeyboardInterrupt


def test_an_interrupted_run_resumes_exactly(tmp_path):
    task = tiny_task("ravi", TINY, seed=4)
    full = train(task, tmp_path / "full")
    with pytest.raises(KeyboardInterrupt):
        train(task, tmp_path / "cut", callback=_StopAfterFirstRound())
    cut = train(run_dir=tmp_path / "cut", resume=True)
    assert cut.status == "complete" and cut.path == full.path
    assert cut.total_env_steps == full.total_env_steps
    for k, rec in full.edges.items():
        assert cut.edges[k].weights_sha256 == rec.weights_sha256, k


def test_refuses_a_region_visited_twice():
    bound = bind_task(load_task(ROOT / "specs" / "rooms16-open" / "phi5.yaml"))
    with pytest.raises(
        TrainingError, match=r"u7 \(reach\(1, 1\)\) and u10 \(reach\(1, 1\)\) overlap"
    ):
        SampledRegions(bound).check_disjoint(np.random.default_rng(0))
    bound.close()


def test_the_two_variants_use_their_own_ars():
    """`ravi` trains with the AVI reference's ARS (step 0.3, no stopping rules) whatever the
    task file says; `ravi-plus` with the task file's (phi2: step 1.0, DiRL's rules)."""
    from dirl_cli.methods.base import TrainContext
    from dirl_cli.methods.ravi import REFERENCE_ARS, _Trainer
    from dirl_cli.task.method_config import RAVIPlusConfig

    seen = {}
    for method in ("ravi", "ravi-plus"):
        task = override(load_task(PHI2), method=method)
        assert isinstance(task.method_config, RAVIPlusConfig) == (method == "ravi-plus")
        ctx = TrainContext(bound=bind_task(task), manifest=None, callback=None, run_dir=None)
        seen[method] = _Trainer(ctx).ars
    assert seen["ravi"] == REFERENCE_ARS and seen["ravi"].step_size == 0.3
    assert (
        seen["ravi"].stop_success
        is seen["ravi"].giveup_window
        is seen["ravi"].plateau_window
        is None
    )
    assert seen["ravi-plus"] == load_task(PHI2).learner and seen["ravi-plus"].step_size == 1.0


def test_a_budget_that_ends_before_a_path_exists_saves_the_steps_it_spent(tmp_path):
    # 9-rooms phi3 at 150,000 env steps: the first option alone uses the budget, so no
    # greedy path leads on from u1; the run is saved as failed with every counted step
    spec = ROOT / "specs" / "rooms9" / "phi3.yaml"
    task = override(load_task(spec), method="ravi")
    task = replace(task, method_config=task.method_config.budgeted(150_000))
    run = tmp_path / "run"
    with pytest.raises(TrainingError, match="no way on"):
        train(task, run)
    m = json.loads((run / "manifest.json").read_text())
    assert m["status"] == "failed" and m["path"] is None
    assert 140_000 < m["total_env_steps"] <= 150_000
    res = dirl("eval", run)
    assert res.returncode == 1 and "failed" in res.stderr and "Traceback" not in res.stderr


def test_ravi_plus_retries_options_that_gave_up_when_no_path_has_value(tmp_path):
    """DiRL's retry rule (train.edge_retries): a round whose value iteration finds no path
    of positive value retrains, from scratch and on the episodes left, every option whose
    ARS gave up before any estimate rollout succeeded, at most edge_retries times."""
    settings = {**TINY, "outer_iterations": 1, "option_episodes": 600}
    task = tiny_task("ravi-plus", settings)
    # an ARS that cannot move and gives up after 4 iterations (240 of the 600 episodes; 30
    # directions, the rooms default before issue 30)
    still = replace(task.learner, directions=30, top=15, giveup_window=2, giveup_gain=1e6)
    task = replace(task, learner=replace(still, step_size=0.0))
    m = train(task, tmp_path / "on")
    for rec in m.edges.values():
        assert rec.successes == 0
        # 240 + 240 + the 120 left (two iterations: no give-up window fits)
        assert [r["attempt"] for r in rec.retries] == [0, 1] and rec.iterations == 10
        assert [r["stop"][:7] for r in rec.retries] == ["gave up", "gave up"]
        assert rec.stop == "used its budget (2 iterations)"
        log = [json.loads(x) for x in (tmp_path / "on" / rec.log).read_text().splitlines()]
        assert [x.get("attempt", 0) for x in log] == [0] * 4 + [1] * 4 + [2] * 2
    steps = sum(rec.env_steps for rec in m.edges.values())
    assert m.total_env_steps >= steps > 3 * 4 * 60 * 21  # every attempt's steps are counted
    off = train(replace(task, train=replace(task.train, edge_retries=0)), tmp_path / "off")
    assert all(not r.retries and r.iterations == 4 for r in off.edges.values())
    assert off.total_env_steps < m.total_env_steps
