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

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from dirl_cli.envs.registry import check_env, env_kind, make_sim, predicate_registry
from dirl_cli.graph import AbstractGraph, build_graph
from dirl_cli.predicates import QuantFn
from dirl_cli.predicates.bind import bind_atoms, check_spec, compile_pred
from dirl_cli.spec.ast import Atom, Pred
from dirl_cli.task.config import TaskConfig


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


def bind_task(task: TaskConfig, *, recorded: dict | None = None, **sim_kwargs: Any) -> Bound:
    """Check every atom against the env's predicates, then build graph and functions.

    The simulator is not built here: ``Bound.sim`` calls ``make_sim(task.env, **sim_kwargs)``
    when first used. Raises the first :class:`~dirl_cli.core.errors.SpecError` of the spec.
    ``recorded``: a run's saved graph (its manifest's ``graph``); DiRL's edges are then
    split into the legs it records (none when it records none), not worked out again, so a
    run opens as it was trained whatever this dirl's routes would split today.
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
    from dirl_cli.task.legs import LEG_METHODS, recorded_legs, refine, wants_legs

    if recorded is not None and task.train.method in LEG_METHODS:
        bound.graph, more = recorded_legs(bound, recorded)
    elif wants_legs(task):  # DiRL's edges too long for one edge, split into legs
        bound.graph, more = refine(bound)
    else:
        more = {}
    bound.fns.update({a: f for a, f in more.items() if a not in bound.fns})
    return bound
