"""The binding layer: a task file -> bound spec, abstract graph and a simulator factory.

Every command that needs more than the text of a task goes through here: ``dirl train``
(through its method), ``dirl eval``, ``dirl export`` and ``dirl graph RUN``. Binding checks
every atom of the spec against the environment's predicate registry and compiles the
predicates; it does not build a simulator (but where DiRL's long edges are split into
legs, :mod:`dirl_cli.task.legs`, whose start states it draws). :attr:`Bound.sim` builds one the first time
something needs to step it (a gymnasium env file's module is imported only then, or when
the env kind's predicates need it), and :meth:`Bound.close` closes it if it was built.

``config.load_task`` never builds an environment either, so ``dirl graph TASK`` needs
only the spec: it calls :func:`task_graph`, which binds nothing.

Layering: this module imports config, graph, predicates and the env registry (all light);
it never imports ``train``, a method or a learner.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dirl_cli.core.errors import CheckpointError, DirlError
from dirl_cli.envs.identity import recorded_name
from dirl_cli.envs.registry import check_env, env_kind, make_sim, predicate_registry
from dirl_cli.graph import AbstractGraph, build_graph
from dirl_cli.predicates import QuantFn
from dirl_cli.predicates.bind import bind_atoms, check_spec, compile_pred
from dirl_cli.run.record import RunManifest
from dirl_cli.spec.ast import Atom, Pred
from dirl_cli.task.config import TaskConfig, load_env_file, load_task


@dataclass
class Bound:
    """A task bound to its environment: graph, compiled atoms and a lazy simulator."""

    task: TaskConfig
    graph: AbstractGraph
    fns: dict[Atom, QuantFn]
    sim_factory: Callable[[], Any]
    _sim: Any = field(default=None, repr=False)

    @property
    def sim(self) -> Any:
        """The simulator (a :class:`~dirl_cli.envs.base.VecSim`), built on first use."""
        if self._sim is None:
            self._sim = self.sim_factory()
        return self._sim

    @property
    def sim_built(self) -> bool:
        return self._sim is not None

    def pred_fn(self, pred: Pred) -> QuantFn:
        """One vectorised quantitative function of ``pred`` (atoms of the spec only)."""
        return compile_pred(pred, self.fns)

    def close(self) -> None:
        """Close the simulator if one was built (safe to call more than once)."""
        if self._sim is not None:
            self._sim.close()
            self._sim = None


def task_graph(task: TaskConfig) -> AbstractGraph:
    """The abstract graph of a task's spec; binds nothing and builds no environment."""
    return build_graph(task.spec)


def bind_task(task: TaskConfig, **sim_kwargs: Any) -> Bound:
    """Check every atom against the env's predicates, then build graph and functions.

    The simulator is not built here: ``Bound.sim`` calls ``make_sim(task.env, **sim_kwargs)``
    when first used. Raises the first :class:`~dirl_cli.core.errors.SpecError` of the spec.
    """
    if env_kind(task.env).check_built is not None:  # its errors then name the env file's line
        from dirl_cli.files.yamlio import load_yaml

        check_env(task.env, load_yaml(task.env_path))
    registry = predicate_registry(task.env)
    problems = check_spec(
        task.spec, registry, task.env, path=task.spec_path, source=task.spec_source
    )
    if problems:
        raise problems[0]
    graph = task_graph(task)
    fns = bind_atoms(task.spec, registry, task.env)
    bound = Bound(task, graph, fns, lambda: make_sim(task.env, **sim_kwargs))
    from dirl_cli.task.legs import refine, wants_legs

    if wants_legs(task):  # DiRL's edges too long for one edge, split into legs
        bound.graph, more = refine(bound)
        bound.fns.update({a: f for a, f in more.items() if a not in bound.fns})
    return bound


def load_run_task(run_dir: Path, record: RunManifest, *, trust_code: bool = False) -> TaskConfig:
    """The resolved task saved in a run directory, checked against its record.

    In this order: task.yaml and env.yaml are the run's own files (no symlink out of the
    run); a ``kind: gymnasium`` env.yaml needs ``trust_code`` (nothing is imported before);
    both files have the SHA-256 the record holds; then the task loads and must say what
    the record says (spec, env, settings, graph). See :mod:`dirl_cli.run.integrity`.
    """
    from dirl_cli.run import checkpoint as ck
    from dirl_cli.run import integrity

    run_dir = Path(run_dir)
    tpath = ck.run_file(run_dir, integrity.TASK_FILE)
    epath = ck.run_file(run_dir, integrity.ENV_FILE)
    if not tpath.is_file() or not epath.is_file():
        raise CheckpointError(
            f"{run_dir}: task.yaml or env.yaml is missing; the run directory is damaged"
        )
    try:  # the env file alone first: parsing it imports nothing
        env = load_env_file(epath)
    except DirlError as e:
        raise CheckpointError(f"{run_dir}: the saved env.yaml does not load: {e}") from None
    integrity.require_trust(env, epath, trust_code)
    from dirl_cli.envs import worldfiles

    worldfiles.require_inside(env, run_dir, trust_code, epath)  # before any file is opened
    integrity.check_hashes(run_dir, record)
    try:
        task = load_task(tpath)
    except DirlError as e:
        raise CheckpointError(f"{run_dir}: the saved task does not load: {e}") from None
    name = recorded_name(epath.read_text(encoding="utf-8"), record.env, task.env.name)
    if name != task.env.name:  # a run whose env.yaml was copied without its name
        task = dataclasses.replace(task, env=dataclasses.replace(task.env, name=name))
    integrity.check_task_matches(run_dir, record, task)
    worldfiles.check_unchanged(record.world_files, task.env, epath)
    from dirl_cli.graph.legs import without_legs

    if without_legs(record.graph) != task_graph(task).to_json():  # legs: DiRL.verify checks them
        raise CheckpointError(
            f"{run_dir}: the manifest's graph does not match its task.yaml; the run is damaged"
        )
    if record.start_mode == "replay" and getattr(task.env, "state", None) not in (None, "replay"):
        # trained in replay mode (its states are replay rows): reopened in replay mode, even
        # where this dirl could restore the env's states (MuJoCo physics, say)
        task = dataclasses.replace(task, env=dataclasses.replace(task.env, state="replay"))
    return task
