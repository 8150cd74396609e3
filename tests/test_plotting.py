"""Pictures of the rooms world: what is drawn where, and that PNGs are written."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")  # the `plot` extra

from dirl_cli.envs.rooms.envdef import RoomsEnvDef
from dirl_cli.envs.rooms.plots import OBSTACLE_COLOR, START_COLOR, draw_rooms, plot_trajectories

ROOT = Path(__file__).resolve().parents[1]
NINE = RoomsEnvDef(
    grid=(3, 3),
    blocked_doors=(((0, 1), (1, 1)), ((0, 2), (1, 2)), ((1, 1), (2, 1))),
    obstacles=((1, 0),),
)
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def new_axes():
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure()
    FigureCanvasAgg(fig)
    return fig.add_subplot()


def rects(ax):
    from matplotlib.patches import Rectangle

    return [p for p in ax.patches if isinstance(p, Rectangle)]


def test_draw_rooms_patches():
    from matplotlib.colors import to_rgba

    ax = new_axes()
    draw_rooms(ax, NINE, regions={"S1": (2, 0), "box": ((10.0, 20.0), (12.0, 26.0))})
    patches = rects(ax)
    # frame + 9 rooms + 9 open doors + 1 obstacle + start + 2 regions
    assert len(patches) == 1 + 9 + 9 + 1 + 1 + 2
    by_xy = {(p.get_x(), p.get_y(), p.get_width(), p.get_height()): p for p in patches}
    # s1 is drawn along x, s0 along y: the obstacle (1, 0) box [13, 15] x [3, 5]
    obstacle = by_xy[(3.0, 13.0, 2.0, 2.0)]
    assert obstacle.get_facecolor()[:3] == pytest.approx(to_rgba(OBSTACLE_COLOR)[:3])
    start = by_xy[(3.0, 3.0, 2.0, 2.0)]
    assert start.get_facecolor()[:3] == pytest.approx(to_rgba(START_COLOR)[:3])
    assert (3.0, 23.0, 2.0, 2.0) in by_xy  # region S1, room (2, 0)
    assert (20.0, 10.0, 6.0, 2.0) in by_xy  # the explicit box
    # the open door (0, 0)-(1, 0) is a gap [8, 10] x [3, 5]; the closed (0, 1)-(1, 1) is not
    assert (3.0, 8.0, 2.0, 2.0) in by_xy
    assert (13.0, 8.0, 2.0, 2.0) not in by_xy
    assert [t.get_text() for t in ax.texts] == ["S1", "box"]
    assert ax.get_ylim() == (-2.0, 30.0)


def test_draw_rooms_rejects_bad_regions():
    with pytest.raises(ValueError, match="region"):
        draw_rooms(new_axes(), NINE, regions=[("bad", (1, 2, 3))])


def test_plot_trajectories_writes_png(tmp_path):
    rng = np.random.default_rng(0)
    trajs = [np.cumsum(rng.uniform(-0.3, 0.5, (30, 2)), axis=0) + 4.0 for _ in range(3)]
    edges = [np.repeat([0, 1], 15)[:29] for _ in trajs]  # per step (T - 1)
    out = plot_trajectories(
        NINE,
        trajs,
        tmp_path / "sub" / "t.png",
        edges=edges,
        labels=["(0,0) -> (2,0)", "(2,0) -> (2,2)"],
        regions={"S3": (2, 2)},
        title="test",
    )
    assert out == tmp_path / "sub" / "t.png"
    assert out.read_bytes()[:8] == PNG_MAGIC
    # per-state edge indices (length T), no edges, colours given, an empty list
    plot_trajectories(NINE, trajs, tmp_path / "b.png", edges=[np.zeros(30, int)] * 3)
    plot_trajectories(NINE, trajs, tmp_path / "c.png", colors=["k", "r", "b"])
    plot_trajectories(NINE, [], tmp_path / "d.png")
    for name in "bcd":
        assert (tmp_path / f"{name}.png").read_bytes()[:8] == PNG_MAGIC


def test_plot_trajectories_errors(tmp_path):
    traj = [np.zeros((5, 2)) + 4.0]
    with pytest.raises(ValueError, match="edge sequences"):
        plot_trajectories(NINE, traj, tmp_path / "x.png", edges=[])
    with pytest.raises(ValueError, match="edge indices"):
        plot_trajectories(NINE, traj, tmp_path / "x.png", edges=[[0, 0]])
    with pytest.raises(ValueError, match="colours"):
        plot_trajectories(NINE, traj, tmp_path / "x.png", edges=[[0, 1, 2, 3]], colors=["k"])


def test_plotting_imports_matplotlib_lazily_and_never_pyplot(tmp_path):
    code = (
        "import sys; import dirl_cli.plots, dirl_cli.envs.rooms.plots as p;"
        "assert 'matplotlib' not in sys.modules;"
        "from dirl_cli.envs.rooms.envdef import RoomsEnvDef;"
        f"p.plot_trajectories(RoomsEnvDef(grid=(2, 2)), [], {str(tmp_path / 'x.png')!r});"
        "assert 'matplotlib.pyplot' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)
