"""Same seed, same results: runs pinned to what the code produced, seed 0, on a small
budget (first recorded before the house refactor, commit ce43193; the rooms rows re-pinned
at issue 22 and issue 30, every row at issue 21: edge random streams from the edge's key).

Each row was recorded with ``train(override(load_task(TASK), seed=0,
episodes_per_edge=BUDGET), run_dir)``: the chosen path (None: the search found none),
and per edge [successes, estimate episodes, env_steps, train_env_steps,
estimate_env_steps]. A change to the search, a learner, the edge episodes, the random
streams or the estimate shows up here as a different number.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from dirl_cli.core.errors import TrainingError
from dirl_cli.lifecycle.train import override, train
from dirl_cli.run.checkpoint import read_manifest
from dirl_cli.task.config import load_task

ROOT = Path(__file__).resolve().parents[1]

PINNED = {
    # every row re-pinned on purpose at issue 21: an edge's random streams derive from its
    # edge-store key (world, target, safety, start edges' keys, learner, settings, seed),
    # no longer from (seed, src, dst); before that the rooms rows were issue 22's and the
    # point-mass row ce43193's
    # the rooms rows re-pinned at issue 30: the rooms tasks' ARS has 12 directions, top 6
    # (was 30, 15), docs/benchmarks.md, "Fewer env steps"
    ("specs/rooms9/phi1.yaml", 3000): (
        [0, 1, 2],
        {"0-1": [500, 500, 32272, 22457, 9815], "1-2": [500, 500, 27399, 17018, 10381]},
    ),
    ("specs/rooms9/phi4.yaml", 3000): ([0, 1], {"0-1": [500, 500, 34472, 24545, 9927]}),
    ("specs/rooms16-open/phi2.yaml", 3000): (
        [0, 1, 3],
        {
            "0-1": [500, 500, 60208, 50302, 9906],
            "0-2": [500, 500, 32022, 22039, 9983],
            "1-3": [500, 500, 30122, 20122, 10000],
            "2-3": [500, 500, 25323, 14975, 10348],
        },
    ),
    # re-pinned at issue 27: the gymnasium kind's ARS step size is 1.0 (was 0.3), measured
    # on Acrobot and PointMaze (docs/benchmarks.md, "Gymnasium worlds in YAML"); and again
    # when the kind's plateau_floor became 0.95 and the task lost its `train:` section
    # (steps_per_edge 21, the default, was 15); edges 0-1 and 0-2 re-pinned at issue 27 with
    # 336 env steps more each, the same weights: their targets have two atoms, so the
    # world's scale rollouts (16 x 21 steps) measure them first (dirl_cli/predicates/
    # balance.py; not mixed here, so the reward is the same)
    ("specs/pointmass/two-goals.yaml", 3000): (
        [0, 1, 3],
        {
            "0-1": [500, 500, 18153, 15577, 2576],
            "0-2": [484, 500, 35224, 32777, 2447],
            "1-3": [498, 500, 37817, 35783, 2034],
        },
    ),
}


@pytest.mark.parametrize("task_file, budget", sorted(PINNED), ids=lambda v: str(v))
def test_same_seed_same_results_as_before_the_refactor(task_file, budget, tmp_path):
    want_path, want_edges = PINNED[task_file, budget]
    task = override(load_task(ROOT / task_file), seed=0, episodes_per_edge=budget)
    run_dir = tmp_path / "run"
    if want_path is None:
        with pytest.raises(TrainingError):
            train(task, run_dir)
    else:
        train(task, run_dir)
    m = read_manifest(run_dir)
    got = {
        k: [r.successes, r.episodes, r.env_steps, r.train_env_steps, r.estimate_env_steps]
        for k, r in m.edges.items()
    }
    assert m.path == want_path
    assert got == want_edges
    assert m.total_env_steps == sum(e[2] for e in want_edges.values())
    curve = (run_dir / "curve.jsonl").read_text().splitlines() if want_path else []
    if want_path:  # the learning-curve hook: DiRL writes one row when a run completes
        row = json.loads(curve[0])
        assert len(curve) == 1 and row["env_steps"] == m.total_env_steps
        assert row["path_lower_bound"] == m.path_lower_bound
        # a measured success of the path policy on fresh rollouts, not a product of estimates
        assert row["episodes"] > 0 and row["success"] == pytest.approx(
            round(row["success"] * row["episodes"]) / row["episodes"]
        )
        assert row["ci95"][0] <= row["success"] <= row["ci95"][1]
