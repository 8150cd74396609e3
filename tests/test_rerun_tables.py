"""The kept raw runs of the issue-20 comparison rerun (benchmarks/results/rerun-issue20):
every row traces to its settings, the equal-budget rows are within 2% of DiRL's env steps,
and benchmarks/rerun_tables.py regenerates the tables docs/benchmarks.md shows."""

from __future__ import annotations

import csv
import gzip
import hashlib
import json
import shutil
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import pytest

from tests.conftest import ROOT

KEPT = ROOT / "benchmarks" / "results" / "rerun-issue20"
FOLDERS = [KEPT, *sorted(p.parent for p in KEPT.glob("*/results.csv"))]
RUN_FILES = {"task.yaml", "env.yaml", "manifest.json.gz", "curve.jsonl"}


def rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def tables(*args) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "benchmarks/rerun_tables.py", *map(str, args)],
        capture_output=True, text=True, cwd=ROOT, timeout=120,
    )  # fmt: skip


def test_the_docs_show_the_tables_of_the_kept_runs():
    out = tables(KEPT)
    assert out.returncode == 0, out.stderr
    starts = ("| ", "Every baseline run", "- outside")
    lines = [x for x in out.stdout.splitlines() if x.startswith(starts)]
    assert len(lines) > 100
    docs = (ROOT / "docs" / "benchmarks.md").read_text(encoding="utf-8")
    missing = [x for x in lines if x not in docs]
    assert not missing, f"{len(missing)} lines not in docs/benchmarks.md, e.g. {missing[0]}"


@pytest.mark.parametrize("folder", FOLDERS, ids=lambda p: p.name)
def test_every_row_traces_to_its_settings_and_curve(folder):
    curves = defaultdict(list)
    for c in rows(folder / "curves.csv"):
        curves[(c["run_dir"], c["kind"])].append(c)
    results = rows(folder / "results.csv")
    assert results
    for r in results:
        run = folder / r["run_dir"]
        if r["status"] == "refused":  # no files (git keeps no empty folder): its row says why
            assert r["error"] and not (run.is_dir() and any(run.iterdir())), run
            continue
        files = {p.name for p in run.iterdir()}
        allowed = RUN_FILES | ({"logs"} if r["status"] == "no-path" else set())
        assert files <= allowed, f"{run}: {files - allowed} kept (weights or states?)"
        m = json.loads(gzip.decompress((run / "manifest.json.gz").read_bytes()))
        assert (m["method"], m["seed"], m["total_env_steps"]) == (
            r["method"], int(r["seed"]), int(r["env_steps"])
        ), run  # fmt: skip
        for name, key in (("task.yaml", "task_sha256"), ("env.yaml", "env_sha256")):
            assert hashlib.sha256((run / name).read_bytes()).hexdigest() == m[key], run / name
        curve = run / "curve.jsonl"
        lines = curve.read_text(encoding="utf-8").splitlines() if curve.is_file() else []
        points = [json.loads(x) for x in lines]
        kept = curves[(r["run_dir"], "curve")]
        assert [(p["env_steps"], p["success"]) for p in points if p.get("success") is not None] == [
            (int(c["env_steps"]), float(c["success"])) for c in kept
        ], run
        final = curves[(r["run_dir"], "final")]
        assert len(final) == 1 and final[0]["env_steps"] == r["env_steps"], run
    for env_task in {r["task"] for r in results}:
        env, task = env_task.split("/")
        assert (KEPT / "tasks" / env / f"{task}.yaml").is_file()


def test_equal_budgets_are_within_two_percent_of_dirls_steps():
    """`--budget auto:1`, the paper's equal-budget rule, for every method: each baseline run
    (one that returned no policy too; it records the steps it spent) counts at most DiRL's
    mean steps at its largest k (one over, where the mean was rounded up) and at least 98%
    of them."""
    results = rows(KEPT / "results.csv")
    dirl = defaultdict(list)
    for r in results:
        if r["method"] == "dirl":
            dirl[r["task"]].append(r)
    checked = defaultdict(int)
    for r in results:
        if r["method"] == "dirl" or r["status"] == "refused":
            continue
        assert r["status"] in ("ok", "no-path"), (r["run_dir"], r["status"])
        k = max(int(d["budget"]) for d in dirl[r["task"]])
        steps = [int(d["env_steps"]) for d in dirl[r["task"]] if int(d["budget"]) == k]
        ratio = int(r["env_steps"]) / (sum(steps) / len(steps))
        assert 0.98 <= ratio <= 1.0 + 1e-5, (r["run_dir"], ratio)
        checked[r["method"]] += 1
    assert set(checked) == {"spectrl", "tltl", "qrm", "crm", "hrm", "ravi", "ravi-plus"}
    assert sum(checked.values()) > 300


def test_the_script_draws_the_figures_from_a_small_copy(tmp_path):
    pytest.importorskip("matplotlib")
    small = tmp_path / "kept"
    small.mkdir()
    res = [r for r in rows(KEPT / "results.csv") if r["task"] == "rooms9/phi2"]
    for name, table in (("results.csv", res), ("curves.csv", rows(KEPT / "curves.csv"))):
        keep = {r["run_dir"] for r in res}
        table = [r for r in table if r["run_dir"] in keep]
        with open(small / name, "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=list(table[0]))
            w.writeheader()
            w.writerows(table)
    shutil.copytree(KEPT / "rooms9" / "phi2", small / "rooms9" / "phi2")
    out = tables(small, "--figures", tmp_path / "fig")
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "fig" / "compare-rooms9.png").stat().st_size > 10_000
    assert "| rooms9/phi2 | dirl | 5 |" in out.stdout
