"""SPECTRL and TLTL as methods: train, save, resume after an interrupt, eval, graph, export,
and `dirl compare` on a tiny grid (every budget tiny: these check plumbing, not learning)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from dirl_cli.core.errors import CheckpointError, UsageError
from dirl_cli.lifecycle.evaluate import evaluate, load_run
from dirl_cli.lifecycle.train import override, train
from dirl_cli.run import checkpoint as ck
from dirl_cli.task.config import load_task
from tests.conftest import StopAfter, dirl, write_task

ROOT = Path(__file__).resolve().parents[2]

ARS = {"iterations": 8, "eval_every": 2, "eval_episodes": 20, "directions": 4, "top": 2}


@pytest.fixture
def tiny(tmp_path) -> Path:
    return write_task(
        tmp_path / "tiny.yaml",
        {"episodes_per_edge": 300, "estimate_episodes": 50, "spectrl": ARS, "tltl": ARS},
    )


def _final(run_dir: Path) -> dict:
    m = ck.read_manifest(run_dir)
    return ck.load_tensors(run_dir / m.method_data["final"]["file"])


@pytest.mark.parametrize("method", ["spectrl", "tltl"])
def test_train_interrupt_resume_is_the_uninterrupted_run(method, tiny, tmp_path):
    task = override(load_task(tiny), method=method)
    assert task.method_config.iterations == 8  # train.<method> read from the file
    whole = train(task, tmp_path / "whole")
    assert whole.complete and whole.method == method
    with pytest.raises(KeyboardInterrupt):
        train(task, tmp_path / "cut", callback=StopAfter(2))
    cut = ck.read_manifest(tmp_path / "cut")
    assert cut.status == "interrupted" and cut.method_data["resume"]["iteration"] == 4
    res = dirl("train", "--resume", tmp_path / "cut")
    assert res.returncode == 0, res.stderr
    again = ck.read_manifest(tmp_path / "cut")
    assert again.complete and again.total_env_steps == whole.total_env_steps
    a, b = _final(tmp_path / "whole"), _final(tmp_path / "cut")
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    curve = lambda d: [json.loads(x) for x in (d / "curve.jsonl").read_text().splitlines()]  # noqa: E731
    cw, cc = curve(tmp_path / "whole"), curve(tmp_path / "cut")
    assert [r["env_steps"] for r in cw] == [r["env_steps"] for r in cc]
    assert [r["success"] for r in cw] == [r["success"] for r in cc]
    # steps: 8 iterations of 2 x 4 rollouts and 4 evaluations of 20, H = 20 d + 30 = 50
    assert whole.total_env_steps == 8 * 8 * 50 + 4 * 20 * 50 == cw[-1]["env_steps"]
    assert all(r["episodes"] == 20 and r["ci95"][0] <= r["success"] <= r["ci95"][1] for r in cw)


@pytest.mark.parametrize("method", [pytest.param("spectrl", marks=pytest.mark.slow), "tltl"])
def test_cli_train_eval_graph(method, tiny, tmp_path):
    run = tmp_path / "run"
    res = dirl("train", tiny, "--method", method, "--out", run)
    assert res.returncode == 0, res.stderr
    assert f"done: {method}; last curve point" in res.stdout
    res = dirl("eval", run, "--json", "--episodes", "30")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["episodes"] == 30 and 0.0 <= out["success_rate"] <= 1.0
    res = dirl("graph", run)
    assert res.returncode == 0, res.stderr
    assert f"method {method}" in res.stderr  # it says the run has no edges of its own


@pytest.mark.slow
def test_export_tltl_is_a_plain_mlp_and_spectrl_refuses(tiny, tmp_path):
    pytest.importorskip("torch")
    for method in ("tltl", "spectrl"):
        assert dirl("train", tiny, "--method", method, "--out", tmp_path / method).returncode == 0
    res = dirl("export", tmp_path / "tltl", "--verify", "8")
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "tltl" / "export" / "torchscript" / "policy.pt").is_file()
    res = dirl("export", tmp_path / "spectrl")
    assert res.returncode == 1
    assert "monitor" in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_damaged_policy_is_refused(tiny, tmp_path):
    run = tmp_path / "run"
    train(override(load_task(tiny), method="tltl"), run)
    f = run / ck.read_manifest(run).method_data["final"]["file"]
    data = bytearray(f.read_bytes())
    data[-1] ^= 1
    f.write_bytes(bytes(data))
    with pytest.raises(CheckpointError):
        load_run(run)


def test_settings_are_checked(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text(
        f"env: {ROOT / 'envs' / 'rooms9.yaml'}\nspec: reach(2, 0)\n"
        "train:\n  method: tltl\n  tltl: {directions: 4, top: 9}\n"
    )
    res = dirl("train", p, "--out", tmp_path / "r")
    assert res.returncode == 1 and "cannot exceed" in res.stderr


def test_eval_policy_keeps_monitor_state(tiny, tmp_path):
    run = tmp_path / "run"
    train(override(load_task(tiny), method="spectrl"), run)
    loaded = load_run(run)
    try:
        res = evaluate(loaded, 40, seed=3)
        again = evaluate(loaded, 40, seed=3)
    finally:
        loaded.close()
    assert res.successes == again.successes and res.episodes == 40


def test_compare_tiny_grid_reuses_runs_and_replots(tiny, tmp_path):
    out = tmp_path / "cmp"
    args = ["compare", tiny, "--methods", "dirl,spectrl,tltl", "--seeds", "0-1"]
    args += ["--budget", "3000", "--out", out, "--backend", "serial", "--eval-episodes", "20"]
    res = dirl(*args)
    assert res.returncode == 0, res.stderr
    with open(out / "curves.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    for m in ("dirl", "spectrl", "tltl"):
        mine = [r for r in rows if r["method"] == m]
        assert {r["seed"] for r in mine} == {"0", "1"} and any(r["kind"] == "final" for r in mine)
    base = [r for r in rows if r["method"] == "tltl" and r["kind"] == "curve"]
    assert base and max(int(r["env_steps"]) for r in base) <= 3000  # the budget holds
    assert (out / "compare-rooms9.png").stat().st_size > 0
    stamps = {p: p.stat().st_mtime_ns for p in (out / "runs").rglob("manifest.json")}
    res = dirl(*args)
    assert res.returncode == 0 and "(6 finished already: reused)" in res.stdout
    assert stamps == {p: p.stat().st_mtime_ns for p in (out / "runs").rglob("manifest.json")}
    (out / "compare-rooms9.png").unlink()
    res = dirl("compare", "--plot", "--out", out)
    assert res.returncode == 0 and (out / "compare-rooms9.png").is_file()


def test_seed_ranges():
    from dirl_cli.cli.compare import int_list

    assert int_list("0-4", "--seeds") == [0, 1, 2, 3, 4]
    assert int_list("0-1,7", "--seeds") == [0, 1, 7]
    with pytest.raises(UsageError):
        int_list("3-1", "--seeds")
    with pytest.raises(UsageError):
        int_list("a", "--seeds")


def test_damaged_resume_state_is_refused(tiny, tmp_path):
    run = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        train(override(load_task(tiny), method="spectrl"), run, callback=StopAfter(1))
    f = run / "policy" / "resume.safetensors"
    data = bytearray(f.read_bytes())
    data[-1] ^= 1
    f.write_bytes(bytes(data))
    res = dirl("train", "--resume", run)
    assert res.returncode == 1 and "resume.safetensors" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_the_references_settings_per_world():
    """TLTL's nu/alpha and SPECTRL/TLTL's iterations and C follow the reference on every
    paper rooms task, 16-rooms blocked included; explicit settings win."""
    from types import SimpleNamespace

    from dirl_cli.methods.rollout_method import ars_config
    from dirl_cli.methods.spectrl import PAPER_C
    from dirl_cli.methods.tltl import TltlConfig

    def fake(world, spec):
        return SimpleNamespace(
            task=SimpleNamespace(env=SimpleNamespace(name=world), path=f"{spec}.yaml")
        )

    for world, want in (
        ("rooms9", (0.04, 0.3)),
        ("rooms16-open", (0.03, 0.4)),
        ("rooms16-blocked", (0.03, 0.4)),
    ):
        ars = ars_config(TltlConfig(), fake(world, "phi3"))
        assert (ars.noise, ars.step_size, ars.iterations) == (*want, 1500)
    assert (ars_config(TltlConfig(), fake("pointmass", "x")).noise) == 0.04
    ars = ars_config(TltlConfig(noise=0.1, step_size=0.2), fake("rooms16-open", "phi2"))
    assert (ars.noise, ars.step_size, ars.iterations) == (0.1, 0.2, 1000)
    assert PAPER_C[("rooms16-blocked", "phi3")] == 9.0


@pytest.mark.parametrize("method", ["spectrl", "tltl"])
def test_a_budget_is_spent_to_within_one_direction(method, tmp_path):
    # H = 30: an iteration costs 2 x 4 x 30 = 240 steps, an evaluation 20 x 30 = 600. Each
    # budget ends just after a scheduled evaluation (eval_every 2) with less than another
    # evaluation and a direction left: that evaluation moves to the last iteration, which
    # spends the rest, instead of the run ending up to 660 steps short
    h = 30
    ars = {"iterations": 200, "eval_every": 2, "eval_episodes": 20, "directions": 4, "top": 2,
           "horizon": h}  # fmt: skip
    for budget in (2 * 240 + 600 + 500, 4 * 240 + 2 * 600 + 620, 6_000):
        cfg = {**ars, "env_steps": budget}
        task = load_task(write_task(tmp_path / f"t{budget}.yaml", {method: cfg}))
        m = train(override(task, method=method), tmp_path / f"run{budget}")
        assert budget - 2 * h < m.total_env_steps <= budget, (budget, m.total_env_steps)
