"""benchmarks/gym_family.py: the seeded family of tasks on third-party gymnasium worlds."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest
import yaml

pytest.importorskip("gymnasium")

ROOT = Path(__file__).resolve().parents[1]


def _family_module():
    spec = importlib.util.spec_from_file_location("gym_family", ROOT / "benchmarks/gym_family.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


gf = _family_module()


def test_the_cartpole_witness_does_what_fits_and_refuses_what_does_not():
    assert gf.cartpole_feasible([(1, 1.0)], 0.15)
    assert gf.cartpole_feasible([(1, 0.5), (-1, -0.5)], 0.1)
    # CartPole's start states tilt up to 0.05: a 0.05 tube leaves the controller no room
    assert not gf.cartpole_feasible([(1, 0.5)], 0.05)
    # three full-track legs with the pole within 0.08 do not fit 500 steps (200 a leg)
    assert not gf.cartpole_feasible([(1, 1.0), (-1, -1.0), (1, 1.0)], 0.08)


def test_the_mountaincar_witness_pumps_without_touching_the_flag_too_soon():
    # after right_of(0.0) at full throttle the car is committed to the flag; the witness is not
    assert gf.mountaincar_feasible([(-1, -0.8), (1, 0.0), (-1, -1.1), (1, 0.5)])
    assert not gf.mountaincar_feasible([(-1, -1.3)])  # the track ends at -1.2
    assert gf.witness("(left_of(-0.3) ensuring upright(0.15))")
    assert not gf.witness("left_of(-0.6); left_of(-1.3)")


def test_the_family_keeps_the_tasks_drawn_before_cartpole_was_added():
    tasks = {name: spec for name, _, spec, _ in gf.family(0, 10)}
    # the rows of docs/benchmarks.md's first slice were trained on these
    assert tasks["umaze-01"] == "at(0, -1); at(1, -1)"
    assert tasks["umaze-07"] == "at(-1, 1); at(0, 1); at(1, 0)"
    assert tasks["mountaincar-01"] == (
        "left_of(-0.6); right_of(-0.2); left_of(-0.7); right_of(0.0); left_of(-1.1); right_of(0.5)"
    )
    carts = [spec for name, spec in tasks.items() if name.startswith("cartpole-")]
    assert len(carts) == len(set(carts)) == 10
    for spec in carts:
        legs = spec.split("; ")
        assert 1 <= len(legs) <= 3
        assert all("ensuring upright(" in leg for leg in legs)


def test_written_tasks_hold_env_spec_and_description_only(tmp_path):
    files = gf.write(tmp_path, 0, 2)
    carts = [f for f in files if f.stem.startswith("cartpole-")]
    assert len(carts) == 2
    for f in carts:
        body = yaml.safe_load(f.read_text())
        assert set(body) == {"env", "spec", "description"} and body["env"] == "cartpole"
    env = yaml.safe_load((tmp_path / "envs/cartpole.yaml").read_text())
    assert env == yaml.safe_load((ROOT / "benchmarks/issue27/envs/cartpole.yaml").read_text())
    assert "train" not in env


def test_the_table_by_task_puts_seeds_side_by_side_and_counts(tmp_path):
    rows = tmp_path / "rows.jsonl"
    common = {"task": "cartpole-01", "spec": "right_of(0.5)", "rc": 0, "cpu_s": 3.0}
    rows.write_text(
        "\n".join(
            [
                json.dumps(
                    {**common, "seed": 0, "success": 0.94, "ci95": [0.92, 0.95], "env_steps": 10}
                ),
                json.dumps(
                    {**common, "seed": 1, "success": 1.0, "ci95": [0.99, 1.0], "env_steps": 20}
                ),
                json.dumps({**common, "seed": 2, "rc": 1, "cpu_s": 9.0}),
            ]
        )
    )
    out = gf.by_task([rows])
    assert (
        "| cartpole-01 | `right_of(0.5)` | 0.940 [0.920, 0.950] | 1.000 [0.990, 1.000] | no result (exit 1) | 10 / 20 / - | 3 / 3 / 9 |"
        in out
    )
    assert out.endswith("2 of 3 runs >= 0.9 (1 tasks); 0 of 1 seed-0 runs >= 0.95.")
