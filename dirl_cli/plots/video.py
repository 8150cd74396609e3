"""``dirl eval --video FILE.gif``: an animation of sample rollouts on the world's picture.

Each frame is the world's picture (the rooms map with its doors, obstacle and subgoals; a
gymnasium world's ``plot:`` coordinates with its declared balls, boxes and half-spaces)
with every sampled rollout drawn up to that step, its current state marked. Frames are
drawn with matplotlib (Agg) and written as a looping GIF with Pillow, which matplotlib
already depends on: the ``plot`` extra is all it needs. The Fetch arm is not animated (its
picture is 3-D; MuJoCo's own off-screen rendering is not used).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dirl_cli.envdefs import GymnasiumEnvDef, RoomsEnvDef
from dirl_cli.errors import DirlError

MAX_FRAMES = 200
"""Frames of one animation at most (a longer horizon is drawn every few steps)."""
FPS = 10
SAMPLES = 8
"""Rollouts animated (the first of ``dirl eval --plot``'s sample)."""


def check_animatable(run: Any) -> None:
    """A one-line DirlError when :func:`write_video` cannot draw this run's world (said
    before any rollout)."""
    env = run.bound.task.env
    if isinstance(env, RoomsEnvDef):
        return
    if isinstance(env, GymnasiumEnvDef):
        from dirl_cli.plots.gym_world import axes

        axes(env)  # a gymnasium world needs `plot:` coordinates
        return
    raise DirlError(
        f"--video draws rooms worlds and gymnasium worlds with `plot:` coordinates; "
        f"`{env.kind}` environments are not animated (use --plot for a picture)"
    )


def _background(run: Any, ax: Any, points: np.ndarray):
    """Draw the world on ``ax``; returns (xy of a state array (..., obs_dim), limits)."""
    env = run.bound.task.env
    if isinstance(env, RoomsEnvDef):
        from dirl_cli.plots.rooms import draw_rooms
        from dirl_cli.spec.ast import atoms

        regions = []
        for v in run.path[1:]:
            for a in atoms(run.graph.region(v)):
                if a.name == "reach" and len(a.args) == 2:
                    regions.append((f"u{v}", (int(a.args[0]), int(a.args[1]))))
        draw_rooms(ax, env, regions)
        return (lambda s: s[..., :2][..., ::-1]), None  # rooms pictures plot (s1, s0)
    from dirl_cli.plots.gym_world import _aspect, _draw, _limits, _regions, axes
    from dirl_cli.spec.ast import atoms

    ix, iy, names = axes(env)
    regions = _regions(env, names, atoms(run.bound.task.spec), ix, iy)
    lim = _limits(points[:, [ix, iy]], regions)
    _draw(ax, regions, lim)
    ax.set_xlim(*lim[0])
    ax.set_ylim(*lim[1])
    ax.set_xlabel(names[ix])
    ax.set_ylabel(names[iy])
    _aspect(ax, lim)
    return (lambda s: s[..., [ix, iy]]), lim


def write_video(run: Any, res: Any, out: Path, samples: int = SAMPLES) -> Path:
    """The first ``samples`` rollouts of ``res`` (kept trajectories) animated into the GIF
    ``out``; returns ``out``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from PIL import Image

    if res.trajectories is None:
        raise DirlError("internal: evaluation kept no trajectories to animate")
    check_animatable(run)
    idx = np.arange(min(samples, res.episodes))
    lengths = [int(res.lengths[i]) + 1 for i in idx]
    points = np.concatenate([res.trajectories[i, :n] for i, n in zip(idx, lengths, strict=True)])
    fig = Figure(figsize=(6, 6), dpi=80)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    xy, _ = _background(run, ax, points)
    ok = res.extra.get("satisfied")
    trajs = [xy(res.trajectories[i, :n]) for i, n in zip(idx, lengths, strict=True)]
    lines = [ax.plot([], [], color=f"C{k % 10}", linewidth=1.2, zorder=5)[0] for k in range(len(idx))]
    heads = [ax.plot([], [], "o", color=f"C{k % 10}", markersize=5, zorder=6)[0] for k in range(len(idx))]
    horizon = max(lengths)
    step = max(1, -(-horizon // MAX_FRAMES))
    times = list(range(0, horizon, step))
    if times[-1] != horizon - 1:
        times.append(horizon - 1)
    title = ax.set_title("", fontsize=9)
    frames = []
    for t in times:
        for k, p in enumerate(trajs):
            q = p[: min(t, len(p) - 1) + 1]
            lines[k].set_data(q[:, 0], q[:, 1])
            heads[k].set_data(q[-1:, 0], q[-1:, 1])
        done = "" if t < horizon - 1 else (
            f"; {int(np.sum(ok[idx]))}/{len(idx)} satisfy the spec" if ok is not None else ""
        )  # fmt: skip
        title.set_text(f"{run.record.name}: step {t} of {horizon - 1}, {len(idx)} rollouts{done}")
        fig.canvas.draw()
        rgba = np.asarray(fig.canvas.buffer_rgba())
        frames.append(Image.fromarray(rgba[..., :3].copy()))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    durations = [1000 // FPS] * len(frames)
    durations[-1] = 2000  # the end state held before the loop starts again
    frames[0].save(out, format="GIF", save_all=True, append_images=frames[1:],
                   duration=durations, loop=0)  # fmt: skip
    return out
