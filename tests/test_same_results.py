"""Same seed, same results: runs pinned to what the code before the house refactor
(commit ce43193) produced, seed 0, on a small budget (rooms rows: re-pinned at issue 22).

Each row was recorded at ce43193 with ``train(override(load_task(TASK), seed=0,
episodes_per_edge=BUDGET), run_dir)``: the chosen path (None: the search found none),
and per edge [successes, estimate episodes, env_steps, train_env_steps,
estimate_env_steps]. A change to the search, a learner, the edge episodes, the random
streams or the estimate shows up here as a different number.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from dirl_cli.checkpoint import read_manifest
from dirl_cli.config import load_task
from dirl_cli.errors import TrainingError
from dirl_cli.train import override, train

ROOT = Path(__file__).resolve().parents[1]

PINNED = {
    # the three rooms rows re-pinned on purpose at issue 22 (rooms edges: a reach reward
    # shaped along the route, ARS's heading head, edges no route reaches left untrained);
    # the point-mass row is still ce43193's
    ("specs/rooms9/phi1.yaml", 3000): (
        [0, 1, 2],
        {"0-1": [500, 500, 52442, 42256, 10186], "1-2": [500, 500, 36742, 26339, 10403]},
    ),
    ("specs/rooms9/phi4.yaml", 3000): ([0, 1], {"0-1": [500, 500, 72071, 62000, 10071]}),
    ("specs/rooms16-open/phi2.yaml", 3000): (
        [0, 1, 3],
        {
            "0-1": [500, 500, 72071, 62000, 10071],
            "0-2": [500, 500, 43192, 33249, 9943],
            "1-3": [500, 500, 35696, 25196, 10500],
            "2-3": [500, 500, 45928, 35928, 10000],
        },
    ),
    ("specs/pointmass/two-goals.yaml", 3000): (
        [0, 1, 3],
        {
            "0-1": [500, 500, 17664, 13717, 3947],
            "0-2": [498, 500, 25002, 21192, 3810],
            "1-3": [500, 500, 14289, 10734, 3555],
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
