"""`dirl compare` beyond SPECTRL/TLTL: per-task budgets (N, auto:F, TASK=VALUE) for every
method with one, curve density under a budget, merging into an existing comparison, the
plot's methods (tiny budgets: plumbing, not learning)."""

from __future__ import annotations

import csv
import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dirl_cli.core.errors import UsageError
from dirl_cli.lifecycle.train import override
from dirl_cli.sweep.compare import (
    CURVE_FIELDS,
    Budget,
    dirl_mean_steps,
    mean_curve,
    merge_rows,
    method_colours,
    write_compare_plots,
)
from dirl_cli.sweep.jobs import with_env_steps
from dirl_cli.sweep.results import FIELDS
from dirl_cli.task.config import load_task
from tests.conftest import cli, dirl, write_task

ROOT = Path(__file__).resolve().parents[1]
PHI2 = ROOT / "specs" / "rooms9" / "phi2.yaml"

TINY = {  # the train section of a tiny 9-rooms task
    "episodes_per_edge": 240,
    "estimate_episodes": 40,
    "ravi": {"outer_iterations": 3, "option_episodes": 120, "smdp_rollouts": 10,
             "sample_rollouts": 20, "region_samples": 50, "eval_episodes": 10},
    "qrm": {"eval_episodes": 5, "learning_starts": 200, "train_every": 100, "gradient_steps": 2},
}  # fmt: skip


def final(task, method, k, steps, seed=0, run="r"):
    return {"task": task, "method": method, "seed": seed, "budget": k, "kind": "final",
            "env_steps": steps, "success": 1.0, "run_dir": f"{run}{seed}-{k}"}  # fmt: skip


def test_mean_curve_reads_every_run_at_the_x_asked_for():
    # runs of unequal lengths: the figure's curve is cut where the shortest run ends,
    # but a value read at x takes each run's step function there, held after its last point
    runs = [[(10.0, 0.5), (20.0, 1.0)], [(5.0, 0.2)], [(10.0, 0.0), (30.0, 0.6)]]
    xs, _, _ = mean_curve(runs)
    assert list(xs) == [0.0, 5.0]  # cut at the shortest run's last x
    _, at, std = mean_curve(runs, at=[0.0, 4.0, 10.0, 25.0, 40.0])
    assert np.allclose(at, [0.0, 0.0, (0.5 + 0.2 + 0.0) / 3, (1.0 + 0.2) / 3, (1 + 0.2 + 0.6) / 3])
    assert np.isclose(std[-1], np.std([1.0, 0.2, 0.6]))
    # R-avi's single-point runs (9-rooms phi2, ravi): each seed's one curve point, 1.0, a
    # little before DiRL's mean steps; the cut curve read there gave 0.2, the runs give 1.0
    ravi = [[(x, 1.0)] for x in (109_871.0, 109_900.0, 109_950.0, 109_984.0, 109_980.0)]
    _, at, _ = mean_curve(ravi, at=110_007.0)
    assert at.tolist() == [1.0]
    _, at, _ = mean_curve(ravi, at=109_899.0)
    assert at.tolist() == [0.2]


def test_budget_values_and_entries():
    b = Budget("2e6,phi5=auto:3,rooms16-open/phi1=5_000_000")
    assert b.entry("rooms9/phi2") == ("steps", 2e6)
    assert b.entry("rooms9/phi5") == ("auto", 3.0)
    assert b.entry("rooms16-open/phi1") == ("steps", 5e6)
    assert b.needs_dirl and not Budget("3000").needs_dirl
    assert Budget("phi1=10").entry("rooms9/phi2") is None  # no default: the method's own
    rows = [final("rooms9/phi5", "dirl", 3000, 100), final("rooms9/phi5", "dirl", 30000, 200),
            final("rooms9/phi5", "dirl", 30000, 301, seed=1)]  # fmt: skip
    assert dirl_mean_steps(rows, "rooms9/phi5") == (30000, 250.5)
    got = b.resolve(["rooms9/phi2", "rooms9/phi5", "rooms16-open/phi1"], rows)
    assert got == {"rooms9/phi2": 2_000_000, "rooms9/phi5": 752, "rooms16-open/phi1": 5_000_000}


@pytest.mark.parametrize(
    "text, message",
    [("0", "positive"), ("1.5", "whole number"), ("abc", "positive"), ("auto:-1", "positive"),
     ("fast:3", "auto:F"), ("1,2", "more than one value"), ("phi1=1,phi1=2", "two values"),
     ("=5", "TASK=VALUE"), ("auto:nan", "positive")],
)  # fmt: skip
def test_budget_rejects(text, message):
    with pytest.raises(UsageError, match=message):
        Budget(text)


def test_budget_names_tasks_and_needs_dirl_for_auto():
    with pytest.raises(UsageError, match="did you mean `phi2`"):
        Budget("phi3=10").check_tasks(["rooms9/phi2"])
    Budget("phi2=10,rooms9/phi2=10").check_tasks(["rooms9/phi2"])
    with pytest.raises(UsageError, match="no DiRL run of that task"):
        Budget("auto:2").resolve(["rooms9/phi2"], [final("rooms9/phi1", "dirl", 300, 9)])


def test_budgeted_settings_per_method():
    task = load_task(PHI2)
    qrm = with_env_steps(override(task, method="qrm"), 30_001).method_config
    assert (qrm.env_steps, qrm.eval_every) == (30_001, 2001)  # ~15 curve points
    hrm = with_env_steps(override(task, method="hrm"), 150).method_config
    assert (hrm.env_steps, hrm.eval_every) == (150, 10)
    ravi = with_env_steps(override(task, method="ravi"), 5000).method_config
    assert (ravi.env_steps, ravi.outer_iterations) == (5000, 10_000)
    tltl = with_env_steps(override(task, method="tltl"), 5000).method_config
    assert tltl.env_steps == 5000
    assert with_env_steps(override(task, method="dirl"), 5000) == override(task, method="dirl")


def test_merge_keeps_other_runs_and_replaces_redone_ones():
    old = [final("t", "spectrl", 1, 10, run="a"), final("t", "dirl", 1, 20, run="b"),
           dict(final("t", "dirl", 1, 20, run="b"), kind="curve")]  # fmt: skip
    new = [final("t", "dirl", 1, 25, run="b"), final("t", "qrm", 1, 30, run="c")]
    got = merge_rows(old, new)
    # spectrl kept; b's final redone; b's curve row kept (its run directory is gone)
    assert [(r["method"], r["kind"], r["env_steps"]) for r in got] == [
        ("spectrl", "final", 10), ("dirl", "curve", 20), ("dirl", "final", 25),
        ("qrm", "final", 30)]  # fmt: skip


def test_every_method_has_its_own_colour(tmp_path):
    methods = ["crm", "dirl", "hrm", "qrm", "ravi", "spectrl", "tltl", "new"]
    colours = method_colours(methods)
    assert len(set(colours.values())) == len(methods)
    assert method_colours(["ravi"])["ravi"] == colours["ravi"]  # the same in every plot
    rows = []
    for m in methods[1:]:
        for seed in (0, 1):
            kind_rows = [final("rooms9/phi2", m, 300, 1000, seed, run=m)]
            if m != "dirl":
                kind_rows += [dict(kind_rows[0], kind="curve", env_steps=x, success=x / 1000)
                              for x in (200, 600)]  # fmt: skip
            rows += [dict(r, env="rooms9") for r in kind_rows]
    (path,) = write_compare_plots(rows, tmp_path)
    assert path.name == "compare-rooms9.png" and path.stat().st_size > 0
    (close,) = write_compare_plots(rows, tmp_path, xmax=400)
    assert close.name == "compare-rooms9-to-400.png" and close.read_bytes() != path.read_bytes()


def test_xmax_needs_plot(tmp_path):
    from dirl_cli.cli.compare import main

    with pytest.raises(UsageError, match="--xmax only goes with --plot"):
        main([Path("specs/rooms9/phi2.yaml")], tmp_path, xmax=1e6)


def test_bad_compare_flags_are_one_line_usage_errors(capsys, tmp_path):
    task = ROOT / "specs" / "rooms9" / "phi2.yaml"
    cases = [
        ([task], "Missing option '--out'"),
        ([task, "--out", tmp_path, "--xmax", "1e6"], "--xmax only goes with --plot"),
        (["--out", tmp_path, "--plot", "--xmax", "abc"], "--xmax"),
        (["--out", tmp_path, "--plot", "--xmax", "-1"], "--xmax must be a positive number"),
        (["--out", tmp_path], "give at least one task file"),
        ([task, "--out", tmp_path, "--backend", "x"], "is not one of"),
        ([task, "--out", tmp_path, "--methods", ","], "names no method"),
        ([task, "--out", tmp_path, "--methods", "dirl,dirl"], "repeats a method"),
        ([task, "--out", tmp_path, "--seeds", "0-x"], "not a number or a range"),
        ([task, "--out", tmp_path, "--dirl-budgets", "0,3"], "at least 1"),
        ([task, "--out", tmp_path, "--dirl-budgets", "3,3"], "repeats a value"),
        ([task, "--out", tmp_path, "--jobs", "x"], "--jobs"),
        ([task, "--out", tmp_path, "--store", tmp_path, "--no-store"], "exclude each other"),
        ([task, "--out", tmp_path, "--seeds", "0", "1"], "1: no such task file"),
        ([task, "--out", tmp_path, "--bogus"], "--bogus"),
    ]  # fmt: skip
    for args, msg in cases:
        code, out, err = cli(capsys, "compare", *args)
        assert code == 1, (args, out, err)
        assert msg in err and err.startswith("error: "), (args, err)
        assert len(err.strip().splitlines()) == 1, err
    code, out, _ = cli(capsys, "compare", "--help")
    assert code == 0 and "--dirl-budgets" in out and "auto:3" in out


def test_compare_auto_budget_merges_into_an_existing_comparison(tmp_path):
    """DiRL first, then R-avi and QRM at auto:0.5 of DiRL's env steps, into a directory
    whose tables already hold another method's rows (which must survive)."""
    task = write_task(
        tmp_path / "tmp" / "tiny.yaml", TINY, evaluate={"episodes": 20, "horizon": 60}
    )
    out = tmp_path / "cmp"
    out.mkdir()
    old = final("tmp/tiny", "spectrl", 240, 777, run="/gone/run")
    with open(out / "curves.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CURVE_FIELDS, restval="")
        w.writeheader()
        w.writerow(old | {"env": "rooms9"})
        w.writerow(old | {"env": "rooms9", "kind": "curve", "env_steps": 500})
    with open(out / "results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS, restval="")
        w.writeheader()
        w.writerow({"task": "tmp/tiny", "method": "spectrl", "status": "ok",
                    "run_dir": "/gone/run0-240"})  # fmt: skip
    args = ["compare", task, "--methods", "dirl,ravi,qrm", "--seeds", "0", "--out", out,
            "--budget", "auto:0.5", "--backend", "serial", "--eval-episodes", "10"]  # fmt: skip
    res = dirl(*args)
    assert res.returncode == 0, res.stderr
    with open(out / "curves.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    by = {m: [r for r in rows if r["method"] == m] for m in ("dirl", "ravi", "qrm", "spectrl")}
    assert [r["env_steps"] for r in by["spectrl"]] == ["777", "500"]  # kept
    cap = -(-int(next(r for r in by["dirl"] if r["kind"] == "final")["env_steps"]) // 2)
    assert f"budgets: tmp/tiny {cap:,}" in res.stdout
    qrm = [int(r["env_steps"]) for r in by["qrm"] if r["kind"] == "curve"]
    assert 10 <= len(qrm) <= 16 and max(qrm) <= cap  # ~15 points within the budget
    ravi = [int(r["env_steps"]) for r in by["ravi"] if r["kind"] == "curve"]
    assert ravi[-1] >= cap and all(x < cap for x in ravi[:-1])  # stops after crossing it
    assert all(r["run_dir"].endswith(f"-b{cap}-s0") for r in by["ravi"] + by["qrm"])
    with open(out / "results.csv", newline="") as f:
        methods = sorted(r["method"] for r in csv.DictReader(f))
    assert methods == ["dirl", "qrm", "ravi", "spectrl"]
    again = dirl(*args)  # everything reused, nothing lost
    assert again.returncode == 0 and "(2 finished already: reused)" in again.stdout
    with open(out / "curves.csv", newline="") as f:
        assert len(list(csv.DictReader(f))) == len(rows)
    table = subprocess.run(
        [sys.executable, "benchmarks/summarize_compare.py", out / "curves.csv"],
        capture_output=True, text=True, cwd=ROOT, timeout=60,
    )  # fmt: skip
    assert table.returncode == 0, table.stderr
    assert {"| tmp/tiny | ravi |", "| tmp/tiny | qrm |"} <= {
        line[: line.index("|", 12) + 1] for line in table.stdout.splitlines()[2:]
    }


@pytest.mark.parametrize("method", ["ravi", "ravi-plus"])
def test_ravi_budget_is_logged_in_the_record(tmp_path, method):
    """Both variants stop inside the round that reaches the budget, never past it
    (ravi-plus's early-stop checks, 500 rollouts, do not fit: it trains without them)."""
    from dirl_cli.lifecycle.train import train

    task = override(load_task(PHI2), method=method)
    tiny = dict(option_episodes=120, smdp_rollouts=10, sample_rollouts=20, region_samples=50,
                eval_episodes=10)  # fmt: skip
    # one ARS iteration counts at most 2 N H = 2 * 30 * 21 = 1260 steps: the budget pays for
    # the first option's two and its estimate, not for the second option
    cfg = dataclasses.replace(task.method_config, **tiny).budgeted(3000)
    m = train(dataclasses.replace(task, method_config=cfg), tmp_path / "run")
    assert m.method_data["stopped"] == "env_steps" and m.method_data["env_steps_budget"] == 3000
    assert m.method_data["ravi_state"]["iteration"] == 1
    assert 3000 - (1260 + 21) <= m.total_env_steps <= 3000  # stopped inside the round
    assert len(m.edges) == 1 and m.path_edges == list(m.edges)
