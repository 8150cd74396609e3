"""A new user's first hour: shipped worlds from any folder, measured defaults, envs/init/show,
diagnosed failures, honest bounds, readable help, and the chosen path in piped output."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest
import yaml

from dirl_cli.core.errors import ConfigError, DirlError
from dirl_cli.core.stats import bound_words, path_bound, wilson_interval
from dirl_cli.files.dataclass_yaml import fill
from dirl_cli.files.yamlio import load_yaml
from dirl_cli.task.catalog import shipped_envs, shipped_tasks
from dirl_cli.task.config import TrainConfig, load_task
from dirl_cli.task.defaults import with_defaults

ROOT = Path(__file__).resolve().parents[1]
RETURN_TRIP = "reach(0, 2); reach(0, 0); (reach(2, 0) ensuring avoid(1, 0)); reach(2, 2)"


def run_cli(args, capsys):
    from dirl_cli.cli import app

    try:
        app([str(a) for a in args])
        code = 0
    except SystemExit as e:
        code = e.code or 0
    out = capsys.readouterr()
    return code, out.out, out.err


def test_every_named_world_and_example_ships_in_the_package():
    assert set(shipped_envs()) == {
        "rooms9",
        "rooms16-open",
        "rooms16-blocked",
        "fetch",
        "pointmass",
        "pointmaze-umaze",
        "mountaincar",
        "cartpole",
    }
    for path in shipped_envs().values():
        assert "dirl_cli/data/envs" in path.as_posix()
    assert {
        "rooms9/phi5",
        "fetch/pick-and-place",
        "pointmass/two-goals",
        "pointmaze-umaze/corners",
        "mountaincar/swing",
        "cartpole/shuttle",
    } <= set(shipped_tasks())
    # the checkout's envs/ and specs/ are the same files, not copies
    assert (ROOT / "envs" / "rooms9.yaml").resolve() == shipped_envs()["rooms9"].resolve()


def test_a_named_env_resolves_from_a_folder_without_envs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "t.yaml").write_text(f"env: rooms9\nspec: {RETURN_TRIP}\n")
    task = load_task(tmp_path / "t.yaml")
    assert task.env_path == shipped_envs()["rooms9"]
    (tmp_path / "p.yaml").write_text("env: pointmass\nspec: near(3, 3)\n")
    assert load_task(tmp_path / "p.yaml").env.env_id.startswith("dirl_cli.examples.pointmass")
    (tmp_path / "typo.yaml").write_text("env: rooms10\nspec: reach(0, 1)\n")
    with pytest.raises(ConfigError, match=r"dirl envs.*did you mean `rooms\d+"):
        load_task(tmp_path / "typo.yaml")


def test_defaults_only_tasks_get_the_measured_settings(tmp_path):
    (tmp_path / "r.yaml").write_text(f"env: rooms9\nspec: {RETURN_TRIP}\n")
    t = load_task(tmp_path / "r.yaml")
    assert (t.train.algo, t.train.episodes_per_edge, t.train.steps_per_edge) == ("ars", 30000, 21)
    assert t.learner.step_size == 1.0 and (t.learner.directions, t.learner.top) == (30, 15)
    (tmp_path / "f.yaml").write_text("env: fetch\nspec: NearObj; HoldingObj\n")
    f = load_task(tmp_path / "f.yaml")
    assert (f.train.algo, f.train.steps_per_edge, f.train.estimate_episodes) == ("td3", 40, 1000)
    (tmp_path / "own.yaml").write_text(
        f"env: rooms9\nspec: {RETURN_TRIP}\ntrain: {{ars: {{step_size: 0.3}}, steps_per_edge: 25}}\n"
    )
    own = load_task(tmp_path / "own.yaml")  # keys the file gives win, one by one
    assert own.learner.step_size == 0.3 and own.learner.top == 15 and own.train.steps_per_edge == 25
    (tmp_path / "g.yaml").write_text("env: pointmass\nspec: near(3, 3)\n")
    # measured at issue 27 on Acrobot and PointMaze (docs/benchmarks.md)
    assert load_task(tmp_path / "g.yaml").learner.step_size == 1.0


@pytest.mark.parametrize(
    "name", sorted(n for n in shipped_tasks() if n.split("/")[0].startswith(("rooms", "fetch")))
)
def test_shipped_task_files_train_exactly_as_before(name):
    """The defaults table never changes what a shipped rooms or Fetch task file resolves to
    (the gymnasium kind's defaults changed on purpose at issue 27, measured on third-party
    worlds; its shipped tasks train on them, their results re-pinned in test_same_results)."""
    path = shipped_tasks()[name]
    loc = load_yaml(path)
    kind = load_task(path).env.kind
    assert kind in ("rooms", "fetch"), kind
    from dirl_cli.core.registry import LEARNERS, METHODS

    skip = set(LEARNERS) | set(METHODS)  # learner and method sections are filled apart
    raw = loc.data.get("train") or {}
    merged_raw = with_defaults(kind, raw)
    plain = fill(TrainConfig, raw, loc, ("train",), skip=skip)
    merged = fill(TrainConfig, merged_raw, loc, ("train",), skip=skip)
    for key in ("algo", "episodes_per_edge", "steps_per_edge", "estimate_episodes"):
        assert getattr(plain, key) == getattr(merged, key), key
    cls = LEARNERS[plain.algo].config_class()

    def section(r):  # the learner's settings (an older file may repeat the budget)
        return {k: v for k, v in (r.get(plain.algo) or {}).items() if k != "episodes"}

    assert fill(cls, section(raw), loc) == fill(cls, section(merged_raw), loc)


def test_path_bound_is_the_union_bound_product_of_wilson_limits():
    est, low = path_bound([(500, 500), (490, 500)])
    assert est == pytest.approx(0.98)
    from statistics import NormalDist

    z = NormalDist().inv_cdf(1 - 0.05 / 4)
    want = wilson_interval(500, 500, z)[0] * wilson_interval(490, 500, z)[0]
    assert low == pytest.approx(want) and low < wilson_interval(490, 500)[0] < est
    assert path_bound([(500, 500)] * 8)[1] < path_bound([(500, 500)] * 2)[1]
    words = bound_words([(500, 500), (490, 500)])
    assert "estimate" in words and "95% confidence at least" in words and "union bound" in words


def test_envs_init_and_check(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code, out, _ = run_cli(["envs", "--tasks"], capsys)
    assert code == 0 and "rooms16-blocked" in out and "rooms9/phi5" in out
    code, out, _ = run_cli(["init", "mine", "--env", "rooms16-open"], capsys)
    text = (tmp_path / "mine.yaml").read_text()
    assert code == 0 and yaml.safe_load(text)["env"] == "rooms16-open" and "# train:" in text
    assert run_cli(["check", "mine.yaml"], capsys)[0] == 0
    code, _, err = run_cli(["init", "mine.yaml"], capsys)
    assert code == 1 and "already exists" in err
    code, _, _ = run_cli(["init", "two.yaml", "--example", "pointmass/two-goals"], capsys)
    assert code == 0 and run_cli(["check", "two.yaml"], capsys)[0] == 0
    code, _, err = run_cli(["init", "x.yaml", "--env", "roms9"], capsys)
    assert code == 1 and "did you mean `rooms9`" in err


def test_show_prints_the_rooms_map_with_doors_and_vertex_regions(capsys):
    code, out, _ = run_cli(["show", ROOT / "specs" / "rooms9" / "phi5.yaml"], capsys)
    assert code == 0
    lines = out.splitlines()
    top = lines.index("+-----------+-----------+-----------+")
    # row 2 (top) holds u1 (top-left) and u3 (top-right); below it the (1, 1)-(2, 1) door is shut
    assert re.search(r"\|\s+u1\s+\|\s+\|\s+u3\s+\|", lines[top + 3])
    assert lines[top + 4] == "+----   ----+-----------+----   ----+"
    assert (
        lines[top + 8] == "+----   ----+-----------+-----------+"
    )  # (0,1)-(1,1), (0,2)-(1,2) shut
    assert "#obst" in lines[top + 6] and "start" in lines[top + 10]
    assert "u2: reach(0, 2)" in out
    code, _, err = run_cli(["show", "rooms99"], capsys)
    assert code == 1 and "did you mean" in err


@pytest.mark.skipif(importlib.util.find_spec("matplotlib") is None, reason="the `plot` extra")
@pytest.mark.parametrize("target", ["specs/rooms9/phi5.yaml", "fetch"])
def test_show_plot_writes_a_picture(target, tmp_path, capsys):
    out = tmp_path / "m.png"
    code, _, err = run_cli(
        ["show", ROOT / target if "/" in target else target, "--plot", out], capsys
    )
    assert code == 0, err
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.skipif(importlib.util.find_spec("matplotlib") is None, reason="the `plot` extra")
def test_show_plot_of_an_env_without_render_says_so(tmp_path, capsys):
    env = tmp_path / "pm.yaml"
    env.write_text(
        "".join(
            line
            for line in (ROOT / "envs" / "pointmass.yaml").read_text().splitlines(True)
            if not line.startswith("plot:")
        )
    )
    code, _, err = run_cli(["show", env, "--plot", tmp_path / "p.png"], capsys)
    assert code == 1 and "no render modes" in err and len(err.strip().splitlines()) == 1
    code, _, err = run_cli(["show", "pointmass", "--plot", tmp_path / "q.png"], capsys)
    assert code == 0 and (tmp_path / "q.png").is_file(), err  # drawn on its `plot: {x, y}`


def test_missing_extras_name_the_extra(monkeypatch, tmp_path, capsys):
    import dirl_cli.cli.common as common
    import dirl_cli.core.extras as extras
    import dirl_cli.envs.registry as registry

    monkeypatch.setattr(extras, "find_spec", lambda name: None)  # nothing optional installed
    with pytest.raises(DirlError, match=r'pip install "dirl\[fetch\]"'):
        registry.require_extra("fetch")
    registry.require_extra("rooms")  # nothing needed
    with pytest.raises(DirlError, match=r'pip install "dirl\[plot\]"'):
        common.need_extra("matplotlib", "plot", "--plot")


def test_help_reads_as_words(capsys):
    commands = ([], ["train"], ["eval"], ["graph"], ["check"], ["export"], ["show"], ["init"],
                ["sweep"], ["compare"], ["store"], ["store", "gc"], ["envs"])  # fmt: skip
    for cmd in commands:
        code, out, _ = run_cli([*cmd, "--help"], capsys)
        assert code == 0
        for bad in ("<bool>", "<list", "{run_dir}", "{file", "<path>"):
            assert bad not in out, (cmd, bad)
    assert "RUN_DIR" in run_cli(["eval", "--help"], capsys)[1]
    assert "FILE..." in run_cli(["check", "--help"], capsys)[1]
    sweep = run_cli(["sweep", "-h"], capsys)[1]
    assert "[OPTIONS] TASK..." in sweep and "RAY|PROCESS|SERIAL" in sweep and "'dirl[ray]'" in sweep
    assert "[OPTIONS] [TASK...]" in run_cli(["compare", "--help"], capsys)[1]


def test_failed_edges_are_diagnosed(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "envs").mkdir()
    (tmp_path / "envs" / "shut.yaml").write_text(
        "kind: rooms\ngrid: [2, 2]\nblocked_doors: [[[0, 1], [1, 1]], [[1, 0], [1, 1]]]\n"
    )
    (tmp_path / "shut.yaml").write_text("env: shut\nspec: reach(1, 1)\n")
    code, _, err = run_cli(
        ["train", "shut.yaml", "--out", "r1", "-q", "--episodes-per-edge", "600"], capsys
    )
    # refused before any training, with the closed doors named
    assert code == 1 and "cannot succeed: no route of open doors leads to room (1, 1)" in err
    assert "is closed ((0, 1)-(1, 1), (1, 0)-(1, 1))" in err and not (tmp_path / "r1").exists()
    (tmp_path / "far.yaml").write_text(
        "env: rooms9\nspec: reach(0, 1); reach(1, 1)\ntrain: {steps_per_edge: 21}\n"
    )
    code, _, err = run_cli(
        ["train", "far.yaml", "--out", "r2", "-q", "--episodes-per-edge", "3000"], capsys
    )
    # the route-shaped reward leads it through (0, 0) towards (1, 0), where 21 steps end (in
    # the room, or in its doorway, where some rollouts stop)
    assert code == 1 and ("rollouts ended in room (1, 0)" in err
                          or "rollouts ended in the doorway (0, 0)-(1, 0)" in err)  # fmt: skip
    assert "room (1, 1) is 3 door(s) from room (0, 1)" in err and "train.steps_per_edge:" in err
    assert "reach(1, 0); reach(1, 1)" in err  # a room on the way, as a subgoal


def test_door_distances_follow_open_doors_only():
    from dirl_cli.envs.rooms.advice import door_distances
    from dirl_cli.envs.rooms.sim import RoomsWorld

    world = RoomsWorld(load_task(ROOT / "specs" / "rooms9" / "phi5.yaml").env)
    d = door_distances(world, {(0, 2)})
    assert d[(0, 0)] == 2 and d[(1, 2)] == 5 and d[(2, 2)] == 6 and len(d) == 9


def test_train_progress_bound_and_piped_graph_mark_the_path(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "t.yaml").write_text(
        "env: rooms9\nspec: reach(2, 0) or reach(0, 2)\ntrain: {estimate_episodes: 200}\n"
    )
    code, out, err = run_cli(
        ["train", "t.yaml", "--out", "run", "--episodes-per-edge", "3000"], capsys
    )
    assert code == 0, err
    assert re.search(r"run: 1/2 edges trained, [\d,]+ env steps, [\d.]+ s elapsed", out)
    assert "with 95% confidence at least" in out and ">=" not in out
    code, out, _ = run_cli(["graph", "run"], capsys)  # captured: not a terminal, no styles
    assert code == 0 and "chosen path: u0 -> " in out
    marked = [ln for ln in out.splitlines() if re.match(r"^\W*\*\W", ln)]
    assert len(marked) == 1
    code, out, _ = run_cli(["eval", "run", "--episodes", "100"], capsys)
    assert code == 0 and "training: estimated success" in out


def test_sample_drift_ignores_numbers_and_catches_words():
    from tests.docs_samples import Sample, drift, samples

    page = [
        "```console",
        "$ dirl eval runs/x",
        "x: success 0.990 [95% CI 0.98, 1.0] (990/1000 rollouts)",
        "...",
        "$ dirl graph runs/x",
        "```",
    ]
    s, g = samples(page, 1)
    assert (s.cmd, s.lines[-1], g.lines) == ("dirl eval runs/x", "...", [])
    assert drift(s, "x: success 0.5 [95% CI 0.4, 0.6] (500/1000 rollouts)\nmore\n") is None
    assert "now prints" in drift(s, "x: rate 0.5 [95% CI 0.4, 0.6] (500/1000 rollouts)\n")
    assert s.render("a\nb\nc\n") == ["a", "..."]
    assert Sample(0, "c", 1, ["old"]).render("  ... 1/5 iterations\nnew\n") == ["new"]
