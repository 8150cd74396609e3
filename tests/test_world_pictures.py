"""Pictures of worlds: half-spaces drawn (clipped to the drawn range), axes that cover the
starts, the regions and the trajectories; ``dirl eval --video`` animates sample rollouts
for rooms and for a gymnasium world on its ``plot:`` coordinates."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from dirl_cli.cli import app
from dirl_cli.core.errors import DirlError

pytest.importorskip("matplotlib")

ROOT = Path(__file__).resolve().parents[1]


def polygon_area(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return 0.5 * abs(float(x @ np.roll(y, -1) - y @ np.roll(x, -1)))


def test_clip_halfplane():
    from dirl_cli.plots.gym_world import clip_halfplane

    square = ((0.0, 1.0), (0.0, 1.0))
    assert polygon_area(clip_halfplane(square, [1, 0], 0.5)) == pytest.approx(0.5)
    assert polygon_area(clip_halfplane(square, [-1, 0], -0.25)) == pytest.approx(0.25)
    tri = clip_halfplane(square, [1, 1], 1.0)
    assert len(tri) == 3 and polygon_area(tri) == pytest.approx(0.5)
    assert len(clip_halfplane(square, [1, 0], 2.0)) == 0  # none of it in range
    assert polygon_area(clip_halfplane(square, [1, 0], -5.0)) == pytest.approx(1.0)


def test_halfspace_atoms_are_regions_and_the_axes_cover_them():
    from dirl_cli.plots.gym_world import _limits, _regions, axes
    from dirl_cli.spec.ast import atoms
    from dirl_cli.spec.parser import parse_spec as parse
    from dirl_cli.task.envfile import load_env_file as load_env

    env = load_env(ROOT / "envs" / "mountaincar.yaml")
    ix, iy, names = axes(env)
    regions = _regions(env, names, atoms(parse("right_of(0.5); left_of(-1.0)")), ix, iy)
    assert [(r[0], r[1], r[2], r[3]) for r in regions] == [
        ("right_of(0.5)", "halfspace", [1.0, 0.0], 0.5),
        ("left_of(-1.0)", "halfspace", [-1.0, 0.0], 1.0),
    ]
    starts = np.array([[-0.6, 0.0], [-0.4, 0.0]])  # MountainCar's start states
    (x0, x1), (y0, y1) = _limits(starts, regions)
    assert x0 < -1.0 and x1 > 0.5  # both targets' boundaries are on the picture
    assert y0 < 0.0 < y1


@pytest.fixture(scope="module")
def rooms_run(tmp_path_factory):
    base = tmp_path_factory.mktemp("video")
    task = base / "task.yaml"
    task.write_text(yaml.safe_dump({
        "env": str(ROOT / "envs" / "rooms9.yaml"), "spec": "reach(2, 0); reach(2, 2)",
        "name": "video", "seed": 1, "eval": {"episodes": 5},
        "train": {"ars": {"directions": 4, "top": 2}, "episodes_per_edge": 300,
                  "estimate_episodes": 20},
    }))  # fmt: skip
    run = base / "run"
    try:
        app(["train", str(task), "--out", str(run), "-q", "--no-store"])
    except SystemExit as e:
        assert e.code in (0, None)
    return run


def frames(gif: Path) -> list[np.ndarray]:
    from PIL import Image

    im = Image.open(gif)
    out = []
    for i in range(im.n_frames):
        im.seek(i)
        out.append(np.asarray(im.convert("RGB")))
    return out


def test_video_of_a_rooms_run(rooms_run, tmp_path):
    gif = tmp_path / "rollouts.gif"
    try:
        app(["eval", str(rooms_run), "--episodes", "10", "--video", str(gif)])
    except SystemExit as e:
        assert e.code in (0, None)
    fs = frames(gif)
    from dirl_cli.lifecycle.evaluate import default_horizon, load_run

    run = load_run(rooms_run)
    try:
        horizon = default_horizon(run)
    finally:
        run.close()
    from dirl_cli.plots.video import MAX_FRAMES

    assert 10 < len(fs) <= min(horizon + 1, MAX_FRAMES + 1)  # up to the longest rollout
    assert not np.array_equal(fs[0], fs[-1])  # the rollouts move


@pytest.mark.parametrize(("name", "err"), [("x.mp4", "needs a .gif"), ("x.gif", None)])
def test_video_usage(rooms_run, tmp_path, capsys, name, err, monkeypatch):
    if err is None:  # without matplotlib: one line naming the extra
        import dirl_cli.core.extras as extras

        monkeypatch.setattr(extras, "missing", lambda *ms: list(ms))
        err = 'pip install "dirl[plot]"'
    with pytest.raises(SystemExit) as e:
        app(["eval", str(rooms_run), "--video", str(tmp_path / name)])
    out = capsys.readouterr().err
    assert e.value.code == 1 and err in out and out.count("\n") == 1, out


def test_frame_steps():
    from dirl_cli.plots.video import frame_steps

    assert frame_steps(5, 60) == [0, 1, 2, 3, 4]
    assert frame_steps(370, 60) == [*range(0, 370, 7), 369]
    assert frame_steps(1, 60) == [0]


def test_a_world_without_a_picture_is_not_animated_in_one_line():
    from dirl_cli.envs.defs import GymnasiumEnvDef
    from dirl_cli.plots.video import check_animatable

    env = GymnasiumEnvDef(name="acro", env_id="Acrobot-v1")  # no `plot:` coordinates
    run = SimpleNamespace(bound=SimpleNamespace(task=SimpleNamespace(env=env)))
    with pytest.raises(DirlError, match="--video draws a gymnasium world"):
        check_animatable(run)


def test_video_of_a_gymnasium_world_on_its_plot_coordinates(tmp_path):
    """The point mass of dirl_cli/examples (a gymnasium env), its two balls drawn."""
    task = tmp_path / "task.yaml"
    task.write_text(yaml.safe_dump({
        "env": str(ROOT / "envs" / "pointmass.yaml"), "spec": "near(2, 0)", "name": "pm",
        "seed": 1, "eval": {"episodes": 5},
        "train": {"ars": {"directions": 4, "top": 2}, "episodes_per_edge": 200,
                  "estimate_episodes": 10},
    }))  # fmt: skip
    run, gif = tmp_path / "run", tmp_path / "pm.gif"
    for args in (["train", task, "--out", run, "-q", "--no-store"],
                 ["eval", run, "--episodes", "4", "--video", gif, "--trust-code"]):  # fmt: skip
        try:
            app([str(a) for a in args])
        except SystemExit as e:
            assert e.code in (0, None)
    fs = frames(gif)
    assert len(fs) > 2 and not np.array_equal(fs[0], fs[-1])


def test_a_maze_world_without_walls_is_drawn_with_its_own_maze():
    """PointMaze's env file declares no `walls:`; its pictures still show the maze (read from
    the registered id's maze_map), and the world's definition is left as it is."""
    pytest.importorskip("gymnasium_robotics")
    from dirl_cli.plots.gym_world import axes, wall_boxes
    from dirl_cli.task.config import load_env_file

    root = Path(__file__).resolve().parents[1]
    env = load_env_file(root / "envs" / "pointmaze-umaze.yaml")
    assert env.walls is None
    ix, iy, _ = axes(env)
    boxes = wall_boxes(env, ix, iy)
    # the U-maze: 5 x 5 cells of side 1, 16 border cells and the middle wall's 2 inner ones
    assert len(boxes) == 18
    assert ((-1.5, -0.5), (-0.5, 0.5)) in boxes and ((0.5, -0.5), (1.5, 0.5)) not in boxes
    assert env.walls is None  # a picture only: the definition is unchanged


def test_a_world_with_no_maze_gets_no_walls_in_its_picture():
    from dirl_cli.plots.gym_world import axes, wall_boxes
    from dirl_cli.task.config import load_env_file

    root = Path(__file__).resolve().parents[1]
    env = load_env_file(root / "envs" / "mountaincar.yaml")
    ix, iy, _ = axes(env)
    assert wall_boxes(env, ix, iy) == []
