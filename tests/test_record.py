"""The typed run record: JSON round trip, old manifests, validation."""

from __future__ import annotations

import copy

import pytest

from dirl_cli.core.errors import CheckpointError
from dirl_cli.run.record import FORMAT, EdgeRecord, RunManifest

EDGE = {
    "status": "done", "src": 0, "dst": 1, "target": "reach(1, 0)", "safety": "true",
    "estimate": 0.5, "successes": 1, "episodes": 2, "ci95": [0.1, 0.9], "cost": 0.69,
    "train_env_steps": 10, "estimate_env_steps": 5, "env_steps": 15, "iterations": 1,
    "wall_s": 0.1, "start_path": [], "start_states": 3, "reached_states": 1,
    "architecture": {"kind": "mlp"}, "weights": "edges/0-1.pt", "weights_sha256": "ab",
    "states": "states/0-1.npy", "states_sha256": "cd", "log": "logs/0-1.jsonl",
}  # fmt: skip
OLD = {  # a manifest as dirl wrote it before `method` existed
    "format": FORMAT, "name": "t", "status": "complete", "created": "2026-01-01T00:00:00",
    "spec": "reach(1, 0)", "config": {}, "env": {"kind": "rooms"}, "graph": {"vertices": []},
    "versions": {}, "seed": 0, "edges": {"0-1": EDGE}, "path": [0, 1], "total_env_steps": 15,
    "start_mode": "restore", "search_wall_s": 0.2, "processed": [0, 1], "path_edges": ["0-1"],
    "path_lower_bound": 0.5,
}  # fmt: skip


def test_old_manifest_loads_and_writes_back_with_method():
    m = RunManifest.from_json(copy.deepcopy(OLD))
    assert m.method == "dirl" and m.complete and m.edges["0-1"].successes == 1
    out = m.to_json()
    assert out.pop("method") == "dirl"
    assert out == OLD and list(out) == list(OLD)  # same keys, same order
    assert list(m.edges["0-1"].to_json()) == list(EDGE)


def test_round_trip_keeps_method_data():
    m = RunManifest.from_json(copy.deepcopy(OLD))
    m.method_data = {"monitor": [1, 2]}
    again = RunManifest.from_json(m.to_json())
    assert again == m


@pytest.mark.parametrize(
    "change, words",
    [
        (lambda m: m.update(format="dirl-run/0"), "unsupported run format"),
        (lambda m: m.pop("graph"), "lacks `graph`"),
        (lambda m: m["edges"]["0-1"].update(successes=3), "out of range"),
        (lambda m: m["edges"]["0-1"].update(dst=2), "describes edge 0-2"),
        (lambda m: m.update(total_env_steps=1.5), "must be an integer"),
        (lambda m: m.update(total_env_steps=-1), "must be an integer >= 0"),
        (lambda m: m.update(method=3), "`method` must be a name"),
    ],
)
def test_bad_manifests_are_refused(change, words):
    m = copy.deepcopy(OLD)
    change(m)
    with pytest.raises(CheckpointError, match=words):
        RunManifest.from_json(m, "x/manifest.json")


def test_edge_record_key():
    assert EdgeRecord.from_json("0-1", EDGE).key == "0-1"
