"""`dirl sweep`: a grid of run directories on Ray or a process pool, one tidy CSV, resumable."""

import csv
import json
from pathlib import Path

import pytest

from dirl_cli.lifecycle.train import override, train
from dirl_cli.sweep import FIELDS, make_backend, plan_jobs, run_sweep
from dirl_cli.task.config import load_task
from tests.conftest import StopAfter, cli, dirl

ROOT = Path(__file__).resolve().parents[1]
PHI1, PHI4 = ROOT / "specs/rooms9/phi1.yaml", ROOT / "specs/rooms9/phi4.yaml"


def _rows(out: Path) -> list[dict]:
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert rows and list(rows[0]) == FIELDS
    return rows


def _mtimes(out: Path) -> dict:
    return {p: p.stat().st_mtime_ns for p in sorted((out / "runs").rglob("manifest.json"))}


def _sweep_twice(tmp_path, backend, *extra):
    out = tmp_path / backend
    args = ["sweep", "specs/rooms9/phi1.yaml", "specs/rooms9/phi4.yaml", "--seeds", "0", "1"]
    args += ["--eval-episodes", "200", "--backend", backend, "--out", out]  # shipped budgets
    r = dirl(*args, *extra)
    assert r.returncode == 0, r.stderr
    assert f"backend {backend}" in r.stdout and "[4/4 done, 0 running, 0 failed]" in r.stdout
    rows = _rows(out)
    assert len(rows) == 4 and {r["status"] for r in rows} == {"ok"}
    assert sorted((r["task"], r["seed"]) for r in rows) == [
        ("rooms9/phi1", "0"), ("rooms9/phi1", "1"), ("rooms9/phi4", "0"), ("rooms9/phi4", "1"),
    ]  # fmt: skip
    for r in rows:
        assert r["method"] == "dirl" and r["budget"] == "30000" and r["episodes"] == "200"
        assert 0 <= float(r["ci95_low"]) <= float(r["success"]) <= float(r["ci95_high"]) <= 1
        assert int(r["env_steps"]) > 0 and float(r["wall"]) > 0
        m = json.loads((Path(r["run_dir"]) / "manifest.json").read_text())
        assert m["status"] == "complete" and m["total_env_steps"] == int(r["env_steps"])
    assert (out / "curves-rooms9.png").is_file() and (
        out / "sample-complexity-rooms9.png"
    ).is_file()
    before = _mtimes(out)
    r = dirl(*args, *extra)
    assert r.returncode == 0, r.stderr
    assert "4 of 4 jobs already finished: skipped" in r.stdout and "4 skipped of 4" in r.stdout
    assert _mtimes(out) == before  # nothing was trained again
    assert _rows(out) == rows


def test_sweep_on_a_process_pool_then_skips_everything(tmp_path):
    _sweep_twice(tmp_path, "process", "--jobs", "2")


def test_sweep_on_a_local_ray_then_skips_everything(tmp_path):
    pytest.importorskip("ray")
    _sweep_twice(tmp_path, "ray", "--jobs", "2")


def test_failed_and_crashed_jobs_are_rows_and_a_rerun_retries_only_the_crash(tmp_path, monkeypatch):
    import dirl_cli.sweep.jobs as jobs_mod

    out = tmp_path / "s"
    blocked = ROOT / "specs/rooms16-blocked/phi3.yaml"  # at 300 episodes an edge gets p = 0
    jobs = plan_jobs([PHI1], [0, 1], out, budgets=[3000], eval_episodes=50)
    jobs += plan_jobs([blocked], [0], out, budgets=[300], eval_episodes=50)
    real = jobs_mod._train_and_eval

    def flaky(job, row):
        if job.seed == 1:
            raise RuntimeError("simulated crash")
        return real(job, row)

    monkeypatch.setattr(jobs_mod, "_train_and_eval", flaky)
    res = run_sweep(jobs, out, make_backend("serial"), plots=False)
    status = {r["task"] + f"/s{r['seed']}": r["status"] for r in res.rows}
    assert status == {
        "rooms9/phi1/s0": "ok",
        "rooms9/phi1/s1": "crashed",
        "rooms16-blocked/phi3/s0": "no-path",
    }
    crashed = next(r for r in res.rows if r["status"] == "crashed")
    assert "RuntimeError: simulated crash" in crashed["error"] and crashed["success"] == ""
    nopath = next(r for r in res.rows if r["status"] == "no-path")
    assert int(nopath["env_steps"]) > 0 and nopath["success"] == ""
    assert [r["status"] for r in _rows(out)] == ["ok", "crashed", "no-path"]
    monkeypatch.setattr(jobs_mod, "_train_and_eval", real)
    ran = []
    res = run_sweep(
        jobs, out, make_backend("serial"), plots=False, on_job=lambda j, r, p: ran.append(j.id)
    )
    assert ran == [jobs[1].id] and res.skipped == 2
    assert [r["status"] for r in res.rows] == ["ok", "ok", "no-path"]


def test_an_interrupted_job_is_resumed_from_its_run_directory(tmp_path):
    out = tmp_path / "s"
    (job,) = plan_jobs([PHI1], [0], out, budgets=[1200], eval_episodes=50)
    task = override(load_task(PHI1), seed=0, episodes_per_edge=1200)
    with pytest.raises(KeyboardInterrupt):
        train(task, Path(job.run_dir), callback=StopAfter(1, "on_edge_end"))
    cut = json.loads((Path(job.run_dir) / "manifest.json").read_text())
    assert cut["status"] == "interrupted" and len(cut["edges"]) == 1
    ((key, first),) = cut["edges"].items()
    res = run_sweep([job], out, make_backend("serial"), plots=False)
    assert res.rows[0]["status"] == "ok" and res.skipped == 0
    done = json.loads((Path(job.run_dir) / "manifest.json").read_text())
    assert done["edges"][key] == first  # the saved edge was kept, not retrained
    fresh = train(task, tmp_path / "fresh")
    assert done["path"] == fresh.path and done["total_env_steps"] == fresh.total_env_steps


def test_bad_sweep_input_is_a_one_line_error(tmp_path):
    cases = [
        (["specs/rooms9/phi1.yaml", "--out", tmp_path], "--seeds"),
        (["specs/nope.yaml", "--seeds", "0", "--out", tmp_path], "no such task file"),
        (["specs/rooms9/phi1.yaml", "--seeds", "0", "0", "--out", tmp_path], "repeats"),
        (["specs/rooms9/phi1.yaml", "--seeds", "0", "--out", tmp_path, "--backend", "x"], "is not one of"),
        (["specs/rooms9/phi1.yaml", "--seeds", "0", "--out", tmp_path, "--backend", "process",
          "--address", "auto"], "--address"),
        (["specs/rooms9/phi1.yaml", "--seeds", "0", "--out", tmp_path, "--methods", "dirll"], "did you mean"),
        (["specs/rooms9/phi1.yaml", "--seeds", "0-x", "--out", tmp_path], "not a number or a range"),
        (["specs/rooms9/phi1.yaml", "--seeds", "0", "--budgets", "0,10", "--out", tmp_path], "at least 1"),
        (["specs/rooms9/phi1.yaml", "--seeds", "0-1", "1", "--out", tmp_path], "repeats"),
        (["specs/rooms9/phi1.yaml", "--seeds", "0", "--methods", ",", "--out", tmp_path], "names no method"),
    ]  # fmt: skip
    for args, msg in cases:
        r = dirl("sweep", *args, timeout=120)
        assert r.returncode == 1, (args, r.stdout, r.stderr)  # usage errors too
        assert msg in r.stderr and "Traceback" not in r.stderr, (args, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr


def _sweep_args(monkeypatch, capsys, *args):
    """The arguments ``dirl sweep ARGS`` hands to the sweep (none is run)."""
    import dirl_cli.cli.sweep as cmd

    got = {}
    monkeypatch.setattr(cmd, "main", lambda tasks, seeds, out, **kw: got.update(kw, seeds=seeds))
    code, _, err = cli(capsys, "sweep", *args)
    assert code == 0, err
    return got


def test_sweep_lists_take_spaces_commas_and_ranges_as_compare_does(monkeypatch, capsys):
    spaced = _sweep_args(monkeypatch, capsys, "t.yaml", "--seeds", "0", "1", "2", "--budgets",
                         "3000", "10000", "--methods", "dirl", "qrm", "--out", "D")  # fmt: skip
    compact = _sweep_args(monkeypatch, capsys, "t.yaml", "--seeds", "0-2", "--budgets",
                          "3000,10000", "--methods", "dirl,qrm", "--out", "D")  # fmt: skip
    mixed = _sweep_args(monkeypatch, capsys, "t.yaml", "--seeds", "0,1", "2", "--methods",
                        "dirl,", "qrm", "--out", "D")  # fmt: skip
    assert spaced["seeds"] == compact["seeds"] == mixed["seeds"] == [0, 1, 2]
    assert spaced["budgets"] == compact["budgets"] == [3000, 10000]
    assert spaced["methods"] == compact["methods"] == mixed["methods"] == ["dirl", "qrm"]
    assert mixed["budgets"] is None and mixed["plots"] and not mixed["quiet"]
    # a task file after a list is a task file, not a list value, when an option comes between
    late = _sweep_args(monkeypatch, capsys, "--seeds", "0", "1", "-q", "a.yaml", "--out", "D")
    assert late["seeds"] == [0, 1] and late["quiet"]


def test_bad_sweep_flags_are_one_line_usage_errors(capsys, tmp_path):
    task = ROOT / "specs" / "rooms9" / "phi1.yaml"
    cases = [
        (["--out", tmp_path, "--seeds"], "--seeds takes at least one value"),
        (["--seeds", "--out", tmp_path], "--seeds takes at least one value"),
        (["--seeds", "0", "--out", tmp_path, "--budgets"], "--budgets takes at least one value"),
        (["--seeds", "0", "--out", tmp_path, "--jobs", "x"], "--jobs"),
        (["--seeds", "0", "--out", tmp_path, "--jobs", "0"], "--jobs must be from 1"),
        (["--seeds", "0", "--out", tmp_path, "--workers", "0"], "--workers must be at least 1"),
        (["--seeds", "0", "--out", tmp_path, "--eval-episodes", "1.5"], "--eval-episodes"),
        (["--seeds", "0", "--out", tmp_path, "--bogus"], "--bogus"),
        (["--seeds", "-1", "--out", tmp_path], "`-1` is not a number"),
        (["--seeds", "0", "--budgets", "", "--out", tmp_path], "is not a number"),
        (["--seeds", "0", "1", task, "--out", tmp_path], "is not a number or a range"),
        (["--seeds", "0", "--out", tmp_path, "--store", tmp_path, "--no-store"], "exclude each other"),
    ]  # fmt: skip
    for args, msg in cases:
        code, out, err = cli(capsys, "sweep", task, *args)
        assert code == 1, (args, out, err)
        assert msg in err and err.startswith("error: "), (args, err)
        assert len(err.strip().splitlines()) == 1, err
    code, _, err = cli(capsys, "sweep", "--seeds", "0", "--out", tmp_path)
    assert code == 1 and "Missing argument 'TASK...'" in err and "sweep --help`" in err


def test_sweep_help_and_the_summary_table():
    from dirl_cli.sweep import summary_markdown

    r = dirl("sweep", "--help", timeout=120)
    assert r.returncode == 0 and "--seeds" in r.stdout and "--backend" in r.stdout
    base = {"method": "dirl", "edges": 2, "episodes": 1000, "env": "rooms9", "task": "rooms9/phi1"}
    rows = [
        {**base, "seed": 0, "budget": 3000, "success": 0.9, "env_steps": 1e5, "train_wall_s": 1.0, "status": "ok"},
        {**base, "seed": 1, "budget": 3000, "success": "", "env_steps": 2e5, "train_wall_s": 3.0, "status": "no-path"},
        {**base, "seed": 0, "budget": 6000, "success": 1.0, "env_steps": 3e5, "train_wall_s": 2.0, "status": "ok"},
        {**base, "seed": 1, "budget": 6000, "status": "pending", "success": "", "env_steps": ""},
    ]  # fmt: skip
    md = summary_markdown(rows)
    # the largest budget's row: one seed run (the pending one is left out)
    assert "| rooms9/phi1 | dirl | 2 | 6000 | 1 | 1.000 (1.000) | 0.30 M | 2.0 s | 1000 | 0 |" in md
    # a no-path job counts as success 0 in the curve
    assert "- rooms9/phi1 (dirl): k=3000: 0.45 @ 0.15M; k=6000: 1.00 @ 0.30M" in md
