"""The long checks (`python -m pytest -m slow`): whole tasks trained at real budgets.

- the rooms benchmark at one budget and seed (9-rooms phi5, the paper's Figure 1, k = 30000);
- a task the shipped files do not contain, with defaults only (no `train:` section): the
  bottom-right room, back to the start, the top-left room around the obstacle, then the
  top-right room, seeds 0-2 (measured: 0.984, 0.985, 0.995);
- Fetch PickAndPlace at k = 1000 (measured: 0.932 at seed 0; about 10 minutes on 2 cores);
- the shipped CartPole task, defaults only, seeds 0-2 (measured: 0.996, 1.000, 1.000;
  about 7 s of CPU each).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from dirl_cli.lifecycle.train import override, train
from dirl_cli.task.config import load_task
from tests.conftest import evaluate_run

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


def success(task, run_dir: Path, episodes: int = 1000) -> float:
    train(task, run_dir)
    return evaluate_run(run_dir, episodes, seed=0).rate


def test_rooms9_phi5_benchmark_cell(tmp_path):
    task = override(load_task(ROOT / "specs" / "rooms9" / "phi5.yaml"), seed=0)
    assert success(task, tmp_path / "run") >= 0.9


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_defaults_only_return_trip_then_obstacle(tmp_path, seed):
    path = tmp_path / "task.yaml"
    path.write_text(
        "env: rooms9\n"
        "spec: reach(0, 2); reach(0, 0); (reach(2, 0) ensuring avoid(1, 0)); reach(2, 2)\n"
    )
    task = override(load_task(path), seed=seed)
    assert task.learner.step_size == 1.0  # the measured default, not the paper's 0.3
    assert success(task, tmp_path / "run") >= 0.9


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("name", ["t1", "t2", "t3a", "t3b", "t5"])
def test_issue22_unseen_tasks_defaults_only(tmp_path, name, seed):
    # a give-up that lost a task, a sideways obstacle edge, turning two-door moves and an
    # obstacle task that plateaued (docs/benchmarks.md, "Unseen tasks")
    task = override(
        load_task(ROOT / "benchmarks" / "unseen_tasks" / f"issue22-{name}.yaml"), seed=seed
    )
    assert success(task, tmp_path / "run") >= (0.97 if name == "t5" else 0.95)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cartpole_shuttle_defaults_only(tmp_path, seed):
    # issue 27: `ensuring upright` learns with the Discrete worlds' violation charge
    task = override(load_task(ROOT / "specs" / "cartpole" / "shuttle.yaml"), seed=seed)
    assert success(task, tmp_path / "run") >= (0.95 if seed == 0 else 0.9)


def test_fetch_pick_and_place_k1000(tmp_path):
    pytest.importorskip("gymnasium_robotics")  # the `fetch` extra
    pytest.importorskip("mujoco")
    task = override(
        load_task(ROOT / "specs" / "fetch" / "pick-and-place.yaml"), seed=0, episodes_per_edge=1000
    )
    assert success(task, tmp_path / "run") >= 0.9
