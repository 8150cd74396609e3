"""``dirl eval --video FILE.gif``: an animation of sample rollouts on the world's picture.

Each frame is the picture ``dirl eval --plot`` draws (the env kind's own ``plot_run``: the
rooms map with its doors, obstacle and subgoals; a gymnasium world's ``plot:`` coordinates
with its declared balls, boxes and half-spaces; Fetch's gripper and block paths in 3-D)
of the sampled rollouts cut at that step, so the animation shows what the picture shows,
through the same seam. A gymnasium world's axes are those of the whole rollouts in every
frame. Frames are written as a looping GIF with Pillow, which matplotlib already depends
on: the ``plot`` extra is all it needs. MuJoCo's own off-screen rendering is not used.
"""

from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from dirl_cli.core.errors import DirlError

MAX_FRAMES = 60
"""Frames of one animation at most (a longer rollout is drawn every few steps)."""
FPS = 8
SAMPLES = 8
"""Rollouts animated."""
HOLD_MS = 2000
"""How long the last frame (the rollouts' ends) stays before the loop starts again."""


def check_animatable(run: Any) -> None:
    """A one-line DirlError when the run's world has no picture to animate on (said
    before any rollout): the same check as ``--plot``'s."""
    from dirl_cli.plots.trajectories import check_plottable

    try:
        check_plottable(run)
    except DirlError as e:
        raise DirlError(str(e).replace("--plot", "--video")) from None


def frame_steps(longest: int, frames: int = MAX_FRAMES) -> list[int]:
    """The steps drawn: every ``ceil(longest / frames)``-th state, the last one always."""
    step = max(1, -(-longest // frames))
    times = list(range(0, longest, step))
    if not times or times[-1] != longest - 1:
        times.append(longest - 1)
    return times


def write_video(run: Any, res: Any, out: Path, samples: int = SAMPLES) -> Path:
    """The first ``samples`` rollouts of ``res`` (kept trajectories) animated into the GIF
    ``out``; returns ``out``."""
    from PIL import Image

    from dirl_cli.envs.registry import run_plotter

    if res.trajectories is None:
        raise DirlError("internal: evaluation kept no trajectories to animate")
    check_animatable(run)
    plot = run_plotter(run.bound.task.env)
    idx = np.arange(min(samples, res.episodes))
    labels = [f"edge {k}: {run.record.edges[k].target}" for k in run.path_edges]
    if not labels:  # a method without a path of edges: one group of rollouts
        labels = [f"{run.record.method} rollouts"]
    ok = res.extra.get("satisfied")
    longest = int(res.lengths[idx].max()) + 1
    whole = {**res.extra, "plot_points": _points(run, res, idx)}
    frames = []
    with tempfile.TemporaryDirectory() as tmp:
        for t in frame_steps(longest):
            cut = dataclasses.replace(res, lengths=np.minimum(res.lengths, t), extra=whole)
            title = f"{run.record.name}: step {t} of {longest - 1}, {len(idx)} rollouts"
            if t == longest - 1 and ok is not None:
                title += f"; {int(np.sum(ok[idx]))} satisfy the spec"
            png = plot(run, cut, idx, labels, title, Path(tmp) / f"{t}.png", ok)
            with Image.open(png) as im:
                frames.append(im.convert("RGB"))
    w = max(f.width for f in frames)
    h = max(f.height for f in frames)
    canvas = []
    for f in frames:  # a tight bounding box may differ by a few pixels between frames
        c = Image.new("RGB", (w, h), "white")
        c.paste(f, (0, 0))
        canvas.append(c)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    durations = [1000 // FPS] * len(canvas)
    durations[-1] = HOLD_MS
    canvas[0].save(out, format="GIF", save_all=True, append_images=canvas[1:],
                   duration=durations, loop=0)  # fmt: skip
    return out


def _points(run: Any, res: Any, idx: np.ndarray) -> np.ndarray:
    """Every state of the animated rollouts (a picture whose axes follow its points takes
    them from here, so every frame has the axes of the last)."""
    return np.concatenate([res.trajectories[i, : int(res.lengths[i]) + 1] for i in idx])
