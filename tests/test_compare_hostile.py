"""`dirl compare` and `dirl sweep` on hostile arguments and foreign folders, through the real
entry point: every bad argument is refused before any job starts (nothing under OUT/runs),
duplicate jobs are a usage error, a foreign curves.csv is checked row by row, plot file
names never come from the table unescaped, and plots are bounded."""

from __future__ import annotations

import csv
import time
from pathlib import Path

import pytest

from tests.fuzz import runner

ROOT = Path(__file__).resolve().parents[1]
T = str(ROOT / "specs" / "rooms9" / "phi1.yaml")
BIG = "100000000000000"  # 1e14, as an integer

ARGS = [
    (["compare", T, "--seeds", "9223372036854775808"], 1, "--seeds: 9223372036854775808"),
    (["compare", T, "--dirl-budgets", BIG, "--methods", "dirl"], 1, "`episodes_per_edge` must be"),
    (["compare", T, "--eval-episodes", "100000000000"], 1, "`episodes` must be at most"),
    (["compare", T, "--methods", "qrm,qrm"], 1, "--methods repeats a method"),
    (["compare", T, "--dirl-budgets", "5,5"], 1, "--dirl-budgets repeats a value"),
    (["compare", T, T], 1, "the same task file is given twice"),
    (["compare", T, "--budget", "5000000000000", "--methods", "qrm"], 1, "`env_steps` must be"),
    (["sweep", T, T, "--seeds", "0"], 1, "the same task file is given twice"),
    (["sweep", T, "--seeds", "9223372036854775808"], 1, "--seeds: 9223372036854775808"),
    (["sweep", T, "--seeds", "0", "--budgets", BIG], 1, "`episodes_per_edge` must be"),
    (["sweep", T, "--seeds", "0", "--eval-episodes", "100000000000"], 1, "`episodes` must be"),
    (["sweep", T, "--seeds", "0", "0"], 1, "--seeds repeats a value"),
    (["sweep", T, "--seeds", "0", "--methods", "qrm", "qrm"], 1, "--methods repeats a method"),
    (["compare", "--plot", "--xmax", "nan"], 1, "--xmax must be a positive number"),
    (["compare", "--plot", "--xmax", "inf"], 1, "--xmax must be a positive number"),
    (["compare", "--plot", "--xmax", "-5"], 1, "--xmax must be a positive number"),
]


@pytest.mark.parametrize(
    "args, code, words", ARGS, ids=[" ".join(a[0][:1] + a[0][2:]) for a in ARGS]
)
def test_bad_arguments_are_refused_before_any_job(tmp_path, args, code, words):
    out = tmp_path / "out"
    t0 = time.process_time()
    got, _, err, problem = runner.run_cli([*args, "--out", str(out)])
    assert time.process_time() - t0 < 10
    assert (got, problem) == (code, ""), err
    assert words in err and len(err.strip().splitlines()) == 1, err
    assert not (out / "runs").exists()


ROW = {"task": "rooms9/phi1", "method": "qrm", "seed": "0", "budget": "100", "kind": "curve",
       "env_steps": "1000", "success": "0.5", "ci95_low": "", "ci95_high": "", "episodes": "10",
       "wall_s": "1.0", "env": "rooms9", "run_dir": "r0"}  # fmt: skip


def write_curves(path: Path, rows: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(ROW))
        w.writeheader()
        w.writerows(rows)


BAD_ROWS = [
    ({"budget": "nan"}, "`budget` must be a whole number"),
    ({"budget": "inf"}, "`budget` must be a whole number"),
    ({"env_steps": "-1"}, "`env_steps` must be a finite number"),
    ({"success": "1.5"}, "`success` must be a finite number in [0, 1]"),
    ({"seed": "99999999999999999999"}, "`seed` must be a whole number"),
    ({"kind": "weird"}, "`kind` must be `curve` or `final`"),
    ({"env": ""}, "`env` must be a non-empty text"),
]


@pytest.mark.parametrize("change, words", BAD_ROWS, ids=[str(c[0]) for c in BAD_ROWS])
def test_a_bad_row_of_a_foreign_curves_csv_is_a_located_error(tmp_path, change, words):
    out = tmp_path / "out"
    write_curves(out / "curves.csv", [ROW, ROW | change])
    code, _, err, problem = runner.run_cli(["compare", "--plot", "--out", str(out)])
    assert (code, problem) == (1, ""), err
    assert err.startswith(f"error: {out / 'curves.csv'}:3: ") and words in err, err
    assert not list(out.glob("*.png"))


def test_a_curves_csv_with_too_many_tasks_is_refused_quickly(tmp_path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "out"
    write_curves(out / "curves.csv", [ROW | {"task": f"t/{i}"} for i in range(1001)])
    t0 = time.process_time()
    code, _, err, problem = runner.run_cli(["compare", "--plot", "--out", str(out)])
    assert time.process_time() - t0 < 10
    assert (code, problem) == (1, "") and "1,001 tasks" in err and "at most 3" in err, err
    assert not list(out.glob("*.png"))


def test_plot_names_never_leave_the_folder_and_tasks_go_to_pages(tmp_path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "a" / "b" / "out"
    evil = "x/../../../../" + str(tmp_path / "evil")
    rows = [ROW | {"env": evil}] + [ROW | {"task": f"rooms9/t{i}"} for i in range(13)]
    write_curves(out / "curves.csv", rows)
    code, _, err, problem = runner.run_cli(["compare", "--plot", "--out", str(out)])
    assert (code, problem) == (0, ""), err
    pngs = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*.png"))
    assert all(p.parent == out.relative_to(tmp_path) for p in pngs), pngs
    names = {p.name for p in pngs}
    assert {"compare-rooms9.png", "compare-rooms9-p2.png"} <= names and len(names) == 3, names


@pytest.mark.parametrize(
    "args",
    [["sweep", T, "--seeds", "0", "--workers", "5000"], ["sweep", T, "--seeds", "0", "--jobs", "99999999999"],
     ["compare", T, "--jobs", "0"], ["train", T, "--workers", "5000"]],
)  # fmt: skip
def test_process_counts_are_bounded(tmp_path, args):
    code, _, err, problem = runner.run_cli([*args, "--out", str(tmp_path / "out")])
    assert (code, problem) == (1, ""), err
    assert "1024" in err or "at least 1" in err, err
    assert not (tmp_path / "out" / "runs").exists()
