"""A toy method in one file: the best constant action ("go straight") among a few random
ones, each judged by the spec's monitor on fresh rollouts.

It is the worked example of docs/architecture.md ("Adding a method"): a real method,
resumable after every candidate, that uses only the seam (:class:`MethodBase`,
``ctx.callback``, :mod:`dirl_cli.run.layout`). Registered by one line,
``METHODS["straight"] = ENTRY`` (tests/methods/test_conformance.py does it).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import numpy as np

from dirl_cli.core.errors import CheckpointError
from dirl_cli.core.registry import MethodEntry
from dirl_cli.files.dataclass_yaml import Range
from dirl_cli.methods.base import MethodBase, TrainContext
from dirl_cli.run import checkpoint as ck
from dirl_cli.run import layout
from dirl_cli.run.callbacks import RunFiles
from dirl_cli.run.record import RunManifest
from dirl_cli.task.bind import Bound
from dirl_cli.task.rollouts import curve_row, judged_success

SEARCH = "policy/search.safetensors"  # the best action so far (resume)
FINAL = "policy/final.safetensors"

ENTRY = MethodEntry(
    "tests.methods.straight_line:StraightLine",
    "tests.methods.straight_line:StraightConfig",
    "the best constant action among a few random ones",
    folders=("policy",),
    no_export="a straight-line policy is a toy: evaluate it with `dirl eval`",
)


@dataclass
class StraightConfig:
    """``train.straight``."""

    candidates: Annotated[int, Range(1, 1000)] = 4
    """Random constant actions tried."""
    episodes: Annotated[int, Range(1, 10_000)] = 10
    """Fresh rollouts judging each candidate."""


class Straight:
    """A RolloutPolicy that plays one action forever."""

    def __init__(self, action: np.ndarray):
        self.action = np.asarray(action, dtype=np.float64)

    def reset(self, obs: np.ndarray) -> None:
        self.finished = np.zeros(len(obs), dtype=bool)
        self.progress = np.zeros(len(obs), dtype=np.int64)

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.tile(self.action, (len(obs), 1))

    def observe(self, obs: np.ndarray, stepped: np.ndarray) -> None:
        return None


class StraightLine(MethodBase):
    name = "straight"

    def train(self, ctx: TrainContext) -> RunManifest:
        b, m, cb = ctx.bound, ctx.manifest, ctx.callback
        cfg = b.task.method_config or StraightConfig()
        sim = b.sim
        best, best_wins, tried = np.zeros(sim.act_dim), -1, 0
        if "search" in m.method_data:  # resume after the last candidate saved
            rec = m.method_data["search"]
            best = self._action(ctx.run_dir, rec, sim.act_dim)
            best_wins, tried = int(rec["wins"]), int(rec["tried"])
        cb.on_checkpoint(m)
        cb.on_start(ctx.run_dir, b.graph, 0)
        t0 = time.perf_counter()
        while tried < cfg.candidates:
            rng = np.random.default_rng([b.task.seed, 77, tried])
            action = rng.uniform(sim.act_low, sim.act_high)
            wins, horizon = judged_success(b, Straight(action), cfg.episodes, rng)
            tried += 1
            m.total_env_steps += cfg.episodes * horizon  # every rollout, counted in full
            if wins > best_wins:
                best, best_wins = action, wins
            m.method_data["search"] = self._save(cb, SEARCH, best) | {
                "wins": best_wins, "tried": tried,
            }  # fmt: skip
            cb.on_checkpoint(m)
            cb.on_curve(
                curve_row(m.total_env_steps, wins, cfg.episodes, round(time.perf_counter() - t0, 3))
            )
        m.method_data["final"] = self._save(cb, FINAL, best)
        m.status = "complete"
        cb.on_checkpoint(m)
        cb.on_finish(m)
        return m

    @staticmethod
    def _save(cb, rel: str, action: np.ndarray) -> dict:
        files = RunFiles(tensors={rel: {"action": np.asarray(action, dtype=np.float64)}})
        cb.on_files(files)
        return {"file": rel, "sha256": files.sha256[rel]}

    @staticmethod
    def _action(run_dir: Path, rec: object, act_dim: int) -> np.ndarray:
        if not isinstance(rec, dict):
            raise CheckpointError(f"{run_dir}/manifest.json: the saved action is damaged")
        path = layout.method_file(run_dir, rec.get("file"), ENTRY.folders)
        action = np.asarray(ck.load_tensors(path, rec.get("sha256")).get("action"))
        if action.shape != (act_dim,) or not np.isfinite(action).all():
            raise CheckpointError(f"{path}: not {act_dim} finite action values")
        return action

    def verify(self, run_dir: Path, manifest: RunManifest, bound: Bound) -> None:
        if "search" in manifest.method_data and not manifest.complete:
            self._action(run_dir, manifest.method_data["search"], bound.sim.act_dim)

    def load_policy(self, run_dir: Path, manifest: RunManifest, bound: Bound) -> Straight:
        return Straight(self._action(run_dir, manifest.method_data.get("final"), bound.sim.act_dim))
