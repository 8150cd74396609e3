"""The walk of a ``train:`` setting from the YAML text to its use (benchmarks/settings_walk.py)
returns to no module it left: a setting of the train section is filled and checked in one
pass of files/dataclass_yaml.py (the bounds between fields too, declared beside the fields),
then goes on to the method and the learner."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "settings_walk.py"

RETURNS = {
    "train.steps_per_edge": 0,
    "train.episodes_per_edge": 0,
    "train.estimate_episodes": 0,
    "train.ars.step_size": 0,
    "train.ars.directions": 0,
}
"""The most returns each walk may make (measured: docs/benchmarks.md, "The walk of a setting")."""


def _script():
    spec = importlib.util.spec_from_file_location("settings_walk", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_stays_and_returns_count_a_room_left_and_entered_again():
    walk = _script()
    events = [("a", "f"), ("a", "g"), ("b", "h"), ("a", "f"), ("c", "k"), ("b", "h")]
    stays = walk.stays(events)
    assert stays == [("a", ["f", "g"]), ("b", ["h"]), ("a", ["f"]), ("c", ["k"]), ("b", ["h"])]
    assert walk.returns(stays) == 2
    assert walk.returns(walk.stays([("a", "f"), ("b", "g"), ("c", "h")])) == 0


def test_what_handles_a_setting():
    from dirl_cli.task.config import TrainConfig

    walk = _script()
    keys = ("steps_per_edge", "horizon")
    assert walk.handles(23, keys, 23) and walk.handles({"steps_per_edge": 23}, keys, 23)
    assert walk.handles(TrainConfig(steps_per_edge=23), keys, 23)
    assert not walk.handles(23.0, keys, 23) and not walk.handles(True, keys, 1)
    assert not walk.handles({"train": {"steps_per_edge": 23}}, keys, 23)  # the whole file
    assert not walk.handles(TrainConfig(), keys, 23)


def test_no_setting_walk_returns_to_a_room_it_left():
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    out = subprocess.run(
        [sys.executable, str(SCRIPT), *RETURNS, "--json"],
        capture_output=True, text=True, cwd=ROOT, env=env, check=True, timeout=600,
    )  # fmt: skip
    rows = {r["setting"]: r for r in map(json.loads, out.stdout.splitlines())}
    assert set(rows) == set(RETURNS)
    for setting, most in RETURNS.items():
        row = rows[setting]
        assert row["returns"] <= most, f"{setting}: {row['returns']} returns: {row['walk']}"
        assert row["returns"] == row["stays"] - row["rooms"]
    # each walk ends where the setting is used, and starts where the file's section is read
    assert rows["train.ars.step_size"]["walk"][-1].startswith("algos.ars (")
    assert "v2t_update" in rows["train.ars.step_size"]["walk"][-1]
    assert rows["train.steps_per_edge"]["walk"][0] == "task.defaults (with_defaults)"
    assert rows["train.estimate_episodes"]["walk"][-1].endswith("estimate)")
