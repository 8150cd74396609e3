"""The record format: what ``record.json`` holds and the files beside it, :class:`StoredEdge`
(a record read back), the checks made before a file's data is read (counts within their
inputs' budgets, tensor and ``.npy`` headers, sizes), the log reader, and the lstat checks
that follow no link."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dirl_cli.core.errors import CheckpointError
from dirl_cli.envs.abilities import SCALE_EPISODES
from dirl_cli.run import checkpoint as ck

FORMAT = "dirl-edge/1"
"""The record format (``record.json``'s ``format``)."""
FILES = ("policy.safetensors", "states.npy", "log.jsonl")
MAX_LOG_BYTES = 64 * 1024 * 1024
MAX_RECORD_BYTES = 16 * 1024 * 1024
"""Largest ``record.json`` read (a record is a few kB: its inputs and counts)."""


@dataclass
class StoredEdge:
    """A record read back: what training the edge returned, and its files' contents."""

    key: str
    tensors: dict[str, Any]
    architecture: dict[str, Any]
    states: np.ndarray
    log: list[dict[str, Any]]
    successes: int
    episodes: int
    train_env_steps: int
    estimate_env_steps: int
    wall_s: float
    stop: str
    about: dict[str, Any] = field(default_factory=dict)

    @property
    def env_steps(self) -> int:
        return self.train_env_steps + self.estimate_env_steps


INT_FIELDS = ("successes", "episodes", "train_env_steps", "estimate_env_steps", "reached_states")


def is_regular(path: Path) -> bool:
    """Whether ``path`` is a regular file itself (lstat: not a symlink, FIFO, device, folder)."""
    try:
        return stat.S_ISREG(os.lstat(path).st_mode)
    except OSError:
        return False


def is_real_dir(path: Path) -> bool:
    try:
        return stat.S_ISDIR(os.lstat(path).st_mode)
    except OSError:
        return False


MAX_WALL_S = 1e7
"""Longest training a record may say it took (115 days)."""
TRAIN_STEPS_FACTOR = 4
"""A learner's env steps stay within this many times its budget of episodes of full
length, its check rollouts included (DQN and TD3 skip a check that would pass 3 per episode
of the budget, :data:`dirl_cli.algos.checks.CHECKS_PER_EPISODE`; ARS checks once per
``check_every`` iterations of 2 x directions rollouts)."""


def check_bounds(rpath: Path, data: dict[str, Any], inputs: dict[str, Any]) -> None:
    """The record's counts within what its inputs allow: the estimate's steps within its
    episodes of full length (a replayed start path counted), the learner's within
    :data:`TRAIN_STEPS_FACTOR` times its budget, one log row per iteration at most per episode."""
    t = inputs.get("train") if isinstance(inputs.get("train"), dict) else {}
    steps, budget = t.get("steps_per_edge"), inputs.get("episodes", t.get("episodes_per_edge"))
    if not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in (steps, budget)):
        raise CheckpointError(f"{rpath}: its inputs have no step or episode budget")
    legs = len(inputs.get("start") or []) + 1
    iters = data.get("iterations")
    if not isinstance(iters, int) or isinstance(iters, bool) or not 0 <= iters <= budget:
        raise CheckpointError(f"{rpath}: `iterations` is not a count up to the budget ({budget:,})")
    if data["estimate_env_steps"] > data["episodes"] * steps * legs:
        raise CheckpointError(f"{rpath}: `estimate_env_steps` exceeds its episodes x steps")
    measure = SCALE_EPISODES * steps if "balance_atoms" in t else 0  # its scale rollouts
    if data["train_env_steps"] > TRAIN_STEPS_FACTOR * budget * steps * legs + measure:
        raise CheckpointError(
            f"{rpath}: `train_env_steps` exceeds {TRAIN_STEPS_FACTOR}x its budget"
        )


def policy_class(path: Path, inputs: dict[str, Any]) -> type:
    """The class of a record's policy: the one its learner (``inputs["learner"]["name"]``)
    declares (:meth:`dirl_cli.core.registry.LearnerEntry.policy_class`)."""
    from dirl_cli.core.registry import LEARNERS, learner

    entry = inputs.get("learner")
    name = entry.get("name") if isinstance(entry, dict) else None
    if not isinstance(name, str) or name not in LEARNERS:
        raise CheckpointError(f"{path}: its inputs name no learner of this dirl ({name!r})")
    return learner(name).policy_class()


def policy_shapes(path: Path, data: dict[str, Any]) -> dict[str, tuple[int, ...]] | None:
    """The tensor shapes of the record's ``architecture``, as its policy class says them
    (None: the architecture is not one of that class)."""
    inputs = data.get("inputs")
    cls = policy_class(path, inputs if isinstance(inputs, dict) else {})
    shapes_of = getattr(cls, "shapes", None)
    if shapes_of is None:
        raise CheckpointError(f"{path}: its policy class {cls.__name__} says no tensor shapes")
    return shapes_of(data.get("architecture"))


def check_header(path: Path, name: str, data: dict[str, Any], sim: Any = None) -> None:
    """A record file's size and header fit the record (``policy.safetensors``: the tensors
    of its architecture; ``states.npy``: its reached states, of the world's width where
    ``sim`` is given; ``log.jsonl``: at most :data:`MAX_LOG_BYTES`), read before its data."""
    from dirl_cli.files import safeio

    if name == "log.jsonl":
        if safeio.file_size(path) > MAX_LOG_BYTES:
            raise CheckpointError(f"{path}: larger than {MAX_LOG_BYTES >> 20} MiB")
        return
    if name == "policy.safetensors":
        shapes = policy_shapes(path, data)
        if shapes is None:
            raise CheckpointError(f"{path}: the record's `architecture` is not an MLP's")
        with contextlib.closing(ck._open_data(path, "edge weights")) as f:
            ck._check_shapes(path, ck.tensor_header(f, path), shapes)
        return
    cols = sim.state_dim if sim is not None else None
    with contextlib.closing(ck._open_data(path, "states")) as f:
        _npy_fits(f, path, data["reached_states"], cols)


def _npy_fits(f: Any, path: Path, rows: int, cols: int | None) -> None:
    """The ``.npy`` header of ``f`` says rows x cols (the world's width where known)."""
    shape, _dtype = ck.array_header(f, path)
    if len(shape) != 2 or shape[0] != rows or (cols is not None and shape[1] != cols):
        raise CheckpointError(
            f"{path}: states of shape {shape}, the record says {rows} rows"
            + (f" of {cols} coordinates" if cols is not None else "")
        )


def read_log(path: Path) -> list[dict[str, Any]]:
    from dirl_cli.files import safeio

    if safeio.file_size(path) > MAX_LOG_BYTES:
        raise CheckpointError(f"{path}: larger than {MAX_LOG_BYTES >> 20} MiB")
    try:
        text = safeio.read_bytes(path, MAX_LOG_BYTES).decode("utf-8")
    except UnicodeDecodeError:
        raise CheckpointError(f"{path}: not UTF-8 text") from None
    rows = []
    for n, line in enumerate(text.splitlines(), 1):
        try:
            row = json.loads(line) if len(line) < 1 << 20 else None
        except (ValueError, RecursionError):
            row = None
        if not isinstance(row, dict):
            raise CheckpointError(f"{path}:{n}: not a log row (one JSON object a line)")
        rows.append(row)
    return rows


def remove_path(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(OSError):
            path.unlink()
