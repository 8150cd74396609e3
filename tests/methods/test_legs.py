"""DiRL's long edges split into legs (dirl_cli/task/legs.py) end to end on a world that
declares RouteLength: the legs are edges of the run's graph and path, recorded, shown,
judged on the spec, exported by every backend, resumed and reused from the edge store;
a task that sets its step limit, or another method, keeps the spec's graph."""

import json
from pathlib import Path

import numpy as np
import pytest

from dirl_cli.core.errors import CheckpointError
from dirl_cli.lifecycle.evaluate import load_run
from dirl_cli.lifecycle.train import train
from dirl_cli.task.bind import bind_task
from dirl_cli.task.config import load_task
from tests.conftest import StopAfter, TrainedEdges, dirl, evaluate_run

ROOT = Path(__file__).resolve().parents[2]
SIX_DOORS = f"""env: {ROOT / "dirl_cli" / "data" / "envs" / "rooms16-blocked.yaml"}
spec: reach(3, 3)
seed: 0
"""


def _task(tmp_path: Path, text: str = SIX_DOORS) -> Path:
    p = tmp_path / "six.yaml"
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def six(tmp_path_factory):
    d = tmp_path_factory.mktemp("legs")
    f = _task(d)
    run_dir = d / "run"
    return f, run_dir, train(load_task(f), run_dir)


def test_the_six_door_edge_is_split_into_legs_through_checked_waypoints(tmp_path):
    b = bind_task(load_task(_task(tmp_path)))
    try:
        g = b.graph
        assert [v.leg_of for v in g.vertices] == ["", "", "0-1", "0-1"]
        assert [(e.src, e.dst) for e in g.edges] == [(0, 2), (2, 3), (3, 1)]
        from dirl_cli.spec.printer import to_text

        assert [to_text(v.region) for v in g.vertices[2:]] == ["reach(1, 1)", "reach(2, 2)"]
        # each waypoint's centre box is reachable, and the legs fit one edge's steps
        from dirl_cli.envs.abilities import RegionSampling, RouteLength, get
        from dirl_cli.envs.edge import ROUTE_FIT
        from dirl_cli.task.starts import _edge_starts, edge_ground

        routes, rng = get(b, RouteLength), np.random.default_rng(0)
        for e in g.edges:
            starts = _edge_starts(b, e, get(b, RegionSampling), rng)
            need = routes.route_steps(*edge_ground(b, e), starts)
            assert np.isfinite(need).all()
            assert need.max() <= ROUTE_FIT * b.task.train.steps_per_edge + 1e-9
    finally:
        b.close()


def test_legs_are_edges_of_the_run_recorded_shown_and_judged_on_the_spec(six):
    f, run_dir, m = six
    assert m.status == "complete" and m.path == [0, 2, 3, 1]
    saved = json.loads((run_dir / "manifest.json").read_text())
    assert [v.get("leg_of", "") for v in saved["graph"]["vertices"]] == ["", "", "0-1", "0-1"]
    assert set(m.edges) == {"0-2", "2-3", "3-1"}
    assert all(r.steps_per_edge == 21 for r in m.edges.values())
    assert evaluate_run(run_dir, 300, seed=0).rate >= 0.9  # the spec's monitor, not the graph
    out = dirl("show", f)
    assert out.returncode == 0 and "is split into 3 legs through u2 `reach(1, 1)`" in out.stdout
    out = dirl("graph", run_dir)
    assert out.returncode == 0 and out.stdout.count("waypoint of u0 -> u1") == 2


def test_train_output_names_the_legs(tmp_path):
    r = dirl("train", _task(tmp_path), "--out", tmp_path / "r", "--no-store")
    assert r.returncode == 0, r.stderr
    assert "edge u0 -> u1 `reach(3, 3)` is split into 3 legs" in r.stdout + r.stderr


@pytest.mark.parametrize("fmt", ["torchscript", "onnx"])
def test_every_export_backend_exports_and_verifies_the_legs(six, tmp_path, fmt):
    if fmt == "onnx":
        pytest.importorskip("onnxruntime")
        pytest.importorskip("onnx")
    pytest.importorskip("torch")
    from dirl_cli.export import export_run

    _f, run_dir, _m = six
    _out, manifest = export_run(run_dir, fmt, tmp_path / fmt, verify=50)
    assert manifest["num_stages"] == 3 and manifest["path"] == [0, 2, 3, 1]
    assert [s["target"] for s in manifest["stages"]] == [
        "reach(1, 1)",
        "reach(2, 2)",
        "reach(3, 3)",
    ]


def test_resume_after_a_leg_equals_the_uninterrupted_run(six, tmp_path):
    f, _run_dir, full = six
    cut_dir = tmp_path / "cut"
    with pytest.raises(KeyboardInterrupt):
        train(load_task(f), cut_dir, callback=StopAfter(1, "on_edge_end"))
    trained = TrainedEdges()
    resumed = train(run_dir=cut_dir, resume=True, callback=trained)
    assert list(dict.fromkeys(trained.keys)) == ["2-3", "3-1"]  # (a retry starts its edge again)
    assert resumed.path == full.path
    for key, rec in full.edges.items():
        assert resumed.edges[key].weights_sha256 == rec.weights_sha256, key
    assert resumed.total_env_steps == full.total_env_steps


def test_the_edge_store_reuses_every_leg(six, tmp_path):
    from dirl_cli.store import EdgeStore

    f, _run_dir, full = six
    store = EdgeStore(tmp_path / "store")
    first = train(load_task(f), tmp_path / "a", store=store)
    again = train(load_task(f), tmp_path / "b", store=store)
    for key, rec in full.edges.items():
        assert first.edges[key].weights_sha256 == rec.weights_sha256
        assert again.edges[key].weights_sha256 == rec.weights_sha256
        assert again.edges[key].reused_env_steps == rec.env_steps
    assert again.trained_env_steps == 0


def test_a_run_whose_legs_differ_is_refused(six, tmp_path):
    import shutil

    _f, run_dir, _m = six
    d = tmp_path / "copy"
    shutil.copytree(run_dir, d)
    data = json.loads((d / "manifest.json").read_text())
    data["graph"]["vertices"][2]["region"] = "reach(1, 0)"
    (d / "manifest.json").write_text(json.dumps(data))
    with pytest.raises(CheckpointError, match="other legs"):
        load_run(d)


def test_a_set_step_limit_or_another_method_keeps_the_spec_graph(tmp_path):
    for extra in ("train:\n  steps_per_edge: 80\n", "train:\n  method: ravi\n"):
        b = bind_task(load_task(_task(tmp_path, SIX_DOORS + extra)))
        try:
            assert len(b.graph.vertices) == 2 and not any(v.leg_of for v in b.graph.vertices)
        finally:
            b.close()


class ToyRoutes:
    """:class:`~dirl_cli.envs.abilities.RouteLength` for the toy square of
    ``tests/envs/toy_world.py`` (nothing blocks the straight way; a step moves each
    coordinate by at most 1): the legs' mechanism asks only for the ability."""

    def __init__(self, defn):
        from tests.envs.toy_world import ToyAbilities

        self.toy = ToyAbilities(defn)

    def route_steps(self, target, safe, starts):
        pts = self.toy._grid()
        inside = pts[np.asarray(target(pts)) > 0]
        if not len(inside):
            return np.full(len(starts), np.inf)
        return np.abs(starts[:, None, :] - inside[None]).max(axis=2).min(axis=1)

    def why_unreachable(self, target, safe, starts):
        return ""

    def waypoints(self, target, safe, starts, steps):
        pts = self.toy._grid()
        end = pts[np.asarray(target(pts)) > 0].mean(axis=0)
        here = np.round(np.asarray(starts).mean(axis=0) * 2) / 2  # the start square's centre
        legs = int(np.ceil(np.abs(end - here).max() / (steps - 1)))
        return [
            f"near({x:g}, {y:g})"
            for x, y in (here + (end - here) * k / legs for k in range(1, legs))
        ]


def test_any_world_that_declares_route_length_gets_legs(tmp_path):
    """The toy kind with :class:`ToyRoutes` and route horizons: `near(9, 9)` 8 steps from
    the start, 3 steps an edge (legs of 2), is split into legs through its waypoints; a trajectory
    along them satisfies the spec (the run's success, judged by the spec's monitor)."""
    import dataclasses

    from dirl_cli.envs.registry import ENV_KINDS
    from tests.envs import toy_world

    entry = dataclasses.replace(
        toy_world.ENTRY,
        abilities={**toy_world.ENTRY.abilities, "RouteLength": "tests.methods.test_legs:ToyRoutes"},
    )
    (tmp_path / "toy.yaml").write_text("kind: toy\nname: toy\nsize: 10\n")
    f = tmp_path / "t.yaml"
    f.write_text(
        f"env: {tmp_path / 'toy.yaml'}\nspec: near(9, 9)\nseed: 0\n"
        "train: {steps_per_edge: 3, route_horizon: true, episodes_per_edge: 2000}\n"
        "eval: {episodes: 100}\n"
    )
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(ENV_KINDS, toy_world.KIND, entry)
        b = bind_task(load_task(f))
        try:
            from dirl_cli.spec.printer import to_text

            ways = [to_text(v.region) for v in b.graph.vertices if v.leg_of == "0-1"]
            assert ways == ["near(2.2, 2.2)", "near(3.9, 3.9)", "near(5.6, 5.6)", "near(7.3, 7.3)"]
            assert len(b.graph.edges) == 5
        finally:
            b.close()
        m = train(load_task(f), tmp_path / "run")
        assert m.status == "complete" and len(m.path_edges) == 5
        assert evaluate_run(tmp_path / "run", 100, seed=0).rate >= 0.9


def test_a_run_opens_with_the_legs_it_recorded_not_todays(six, monkeypatch, tmp_path):
    """A saved run binds the legs its manifest records: a dirl whose routes would split the
    edge otherwise (here: not at all) still evaluates and resumes it as it was trained."""
    import shutil

    from dirl_cli.task import legs

    _f, run_dir, m = six
    d = tmp_path / "copy"
    shutil.copytree(run_dir, d)

    def no_split(bound):  # today's routes: the edge stays whole
        return bound.graph, {}

    monkeypatch.setattr(legs, "refine", no_split)
    loaded = load_run(d)
    try:
        assert [v.leg_of for v in loaded.bound.graph.vertices] == ["", "", "0-1", "0-1"]
    finally:
        loaded.bound.close()
    assert evaluate_run(d, 100, seed=0).rate >= 0.9
    resumed = train(run_dir=d, resume=True)
    assert resumed.path == m.path and resumed.total_env_steps == m.total_env_steps
