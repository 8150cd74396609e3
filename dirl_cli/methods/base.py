"""The method seam: ``Method.train(ctx) -> RunManifest`` and ``Method.load_policy``.

A method trains (or resumes) inside a run directory and returns the run record; it saves
only through ``ctx.callback`` (:mod:`dirl_cli.run.callbacks`: the :class:`~dirl_cli.run.callbacks.RunSaver` there
writes every file). Its final policy is a :class:`RolloutPolicy`, so that ``dirl eval``
needs no knowledge of the method: it resets the policy on a batch of start observations,
steps the simulator with ``act`` until the horizon (or until every rollout is
``finished``), and judges each trajectory with the spec's Boolean monitor.

Other methods: SPECTRL and TLTL (:mod:`dirl_cli.methods.rollout_method`) learn one policy
with ARS on whole-rollout rewards (SPECTRL's RolloutPolicy keeps the task monitor's state,
which reads each state in ``act``, before it chooses an edge); QRM, CRM and HRM
learn with TD3 on a product with a reward machine (the machine state is the policy's
state); R-avi plans over the abstract graph. Each reports progress with
``ctx.callback.on_curve(row)`` (rows of env_steps, success, episodes, ci95, wall_s,
appended to ``curve.jsonl``), keeps method-specific data in ``manifest.method_data``,
and sets ``manifest.path``/``path_edges`` only if it has a path.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from dirl_cli.run.callbacks import TrainCallback
from dirl_cli.run.record import RunManifest

if TYPE_CHECKING:  # annotations only: a method module never imports the binding layer
    from dirl_cli.task.bind import Bound


class RolloutPolicy(Protocol):
    """A batched, stateful policy over whole rollouts (n at a time)."""

    finished: np.ndarray
    """(n,) bool: rollouts the policy is done with (their state is frozen from then on)."""
    progress: np.ndarray
    """(n,) int: how far each rollout got (DiRL: path edges completed); 0 when meaningless."""

    def reset(self, obs: np.ndarray) -> None:
        """Start n rollouts at observations ``obs`` (n, obs_dim)."""
        ...

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Actions (n, act_dim) for the current observations (zeros where finished)."""
        ...

    def observe(self, obs: np.ndarray, stepped: np.ndarray) -> None:
        """Update the policy's state after a step; ``stepped`` marks the rollouts stepped."""
        ...


@dataclass
class TrainContext:
    """What a method trains with: the bound task, its run directory and record, and the
    callback that saves and reports."""

    bound: Bound
    run_dir: Path
    manifest: RunManifest
    callback: TrainCallback
    estimate_batch: int | None = None
    workers: int = 1
    """Processes a method may train with at once (DiRL: sibling edges; 1: this one only)."""
    store: Any = None
    """The edge store (:class:`dirl_cli.store.EdgeStore`) a method that trains edges asks
    before training one (registry entry ``edge_store``); None: no store."""


class Method(Protocol):
    """Everything the runtime asks of a method. What it needs to know *without* running
    the method (its run folders, budget, export, plot colour) is plain data in its
    registry entry (:class:`dirl_cli.core.registry.MethodEntry`); the rest is here.
    :class:`MethodBase` gives the defaults."""

    name: str

    def check(self, bound: Bound) -> None:
        """Raise a DirlError saying why the method cannot run this task; ``train.train``
        calls it before it writes anything into the run directory."""
        ...

    def train(self, ctx: TrainContext) -> RunManifest:
        """Train or resume in ``ctx.run_dir``; raise TrainingError when nothing works.
        Every file goes through ``ctx.callback`` into the entry's ``folders``."""
        ...

    def verify(self, run_dir: Path, manifest: RunManifest, bound: Bound) -> None:
        """Check the run's saved files other than the final policy (CheckpointError naming
        the file): before a resume, and before any command uses a run
        (:func:`dirl_cli.run.integrity.verify_saved`, which then loads the final policy of a
        complete run with :meth:`load_policy`, once)."""
        ...

    def load_policy(self, run_dir: Path, manifest: RunManifest, bound: Bound) -> RolloutPolicy:
        """The final policy of a complete run (raises CheckpointError if it cannot)."""
        ...

    def path_policies(self, policy: RolloutPolicy) -> list[Any]:
        """The edge policies along the path of a policy ``load_policy`` returned (what
        ``dirl export`` writes for a method whose entry says ``export: path``); empty
        for a method without a path."""
        ...


class MethodBase:
    """Defaults of :class:`Method`: no check, nothing to verify besides the final policy,
    no path policies. A method overrides what it has."""

    name = ""

    def check(self, bound: Bound) -> None:
        return None

    def verify(self, run_dir: Path, manifest: RunManifest, bound: Bound) -> None:
        return None

    def path_policies(self, policy: RolloutPolicy) -> list[Any]:
        return []
