"""The two registries: learners and methods, by name, imported only when used.

A *learner* (:mod:`dirl_cli.algos`) trains one policy for one reward (ARS, TD3). A
*method* (:mod:`dirl_cli.methods`) turns a specification into learning problems and a
final policy (DiRL's lazy search over the abstract graph; the baselines). Both tables live
here, below ``config`` and ``bind`` in the layering, because ``config.load_task`` needs
them to fill and check ``train.<learner>`` and ``train.<method>`` sections, while the
learners and methods themselves sit above the binding layer.

Adding a learner is one file ``algos/NAME.py`` (a ``learn`` function, see
:class:`~dirl_cli.algos.base.Learner`, and a config dataclass whose fields declare their
ranges with :mod:`dirl_cli.files.dataclass_yaml`) plus one line in :data:`LEARNERS`.
Adding a method is
one file ``methods/NAME.py`` (a subclass of :class:`~dirl_cli.methods.base.MethodBase`,
and optionally a config dataclass) plus one entry in :data:`METHODS`, which says as plain
data what the runtime needs to know about the method without importing it (its run
folders, budget, export, plot colour); no module outside the method knows it by name.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import import_module
from typing import Any, Protocol

from dirl_cli.core.errors import ConfigError, did_you_mean


def _load(ref: str) -> Any:
    module, _, attr = ref.partition(":")
    return getattr(import_module(module), attr)


@dataclass(frozen=True)
class LearnerEntry:
    """Where a learner lives: ``module:attr`` of its learn function and config class."""

    learn: str
    config: str
    summary: str
    policy: str
    """``module:Class`` of the policy its ``learn`` returns: a run's edge policies are rebuilt
    with its ``from_state(tensors, architecture)`` and checked as
    :func:`dirl_cli.run.integrity.check_policy` says (an MLP's arrays)."""
    arithmetic: int = 0
    """Raised when the learner's arithmetic changes what it learns with the same settings
    and streams; from 1 on it is part of its edges' keys (not of their random streams), so
    an edge store never hands back an edge the learner would now learn differently."""

    def learn_fn(self) -> Any:
        """The learner's ``learn`` function (imports its module)."""
        return _load(self.learn)

    def config_class(self) -> type:
        return _load(self.config)

    def policy_class(self) -> type:
        """The class of the policies it returns (imports its module)."""
        return _load(self.policy)


BUDGETS = ("episodes_per_edge", "env_steps")
"""How a method takes a budget: DiRL-like, in episodes per learning problem (``train.
episodes_per_edge``, ``dirl compare --dirl-budgets``; one run per budget, drawn as points);
or in env steps (its settings' ``env_steps``, ``dirl compare --budget``; one run draws a
curve)."""


class BudgetedSettings(Protocol):
    """The settings of a method whose entry says ``budget: "env_steps"``."""

    env_steps: int | None

    def budgeted(self, env_steps: int) -> Any:
        """These settings under a budget of ``env_steps`` (``dirl compare --budget``)."""
        ...


@dataclass(frozen=True)
class MethodEntry:
    """A method, as plain data (nothing is imported until :meth:`create`): where it lives,
    and what the runtime needs to know about it without running it."""

    cls: str
    """``module:Class`` of the method (a :class:`~dirl_cli.methods.base.Method`)."""
    config: str | None
    """``module:Class`` of its settings dataclass (``train.<name>``); None: no settings."""
    summary: str
    """One line for help texts."""
    colour: str = ""
    """Its colour in every comparison plot (matplotlib's ``C0``.. cycle; empty: the next
    colour no other method has)."""
    folders: tuple[str, ...] = ()
    """The run-directory folders it writes (:data:`dirl_cli.run.layout.FOLDERS`)."""
    budget: str | None = None
    """How it takes a budget (:data:`BUDGETS`); None: it takes none."""
    path: bool = False
    """Its final policy follows a path of the abstract graph (``manifest.path``), which a
    complete run must have; its edges carry estimates."""
    export: str | None = None
    """``"path"``: ``dirl export`` writes its path policy; ``"network"``: its one stateless
    network; None: refused with :attr:`no_export`."""
    no_export: str = ""
    """Why ``dirl export`` refuses its runs, in one line (when ``export`` is None)."""
    torch_free: bool = True
    """It trains and evaluates a rooms task without importing torch."""
    graph_note: str = ""
    """What the progress display says about the abstract graph when training starts."""
    edge_store: bool = False
    """It reads and writes the edge store (``dirl train --store``): its edges are learned
    from nothing but their key (``dirl_cli.store``); every other method never sees one."""
    parallel_edges: bool = False
    """It trains sibling edges in worker processes (``dirl train --workers N``); every other
    method trains one policy at a time, and ``--workers`` gets one note line."""
    learners: tuple[str, ...] | None = None
    """The ``train.algo`` values it learns with; None: any learner (DiRL's edges). A task
    file that names another under this method is refused (it would be ignored)."""

    def create(self) -> Any:
        """An instance of the method (imports its module)."""
        return _load(self.cls)()

    def config_class(self) -> type | None:
        return None if self.config is None else _load(self.config)

    @property
    def drawn_as_points(self) -> bool:
        """One point per budget in a comparison (a run ends when its search does)."""
        return self.budget == "episodes_per_edge"


LEARNERS: dict[str, LearnerEntry] = {
    "ars": LearnerEntry(
        "dirl_cli.algos.ars:learn",
        "dirl_cli.algos.ars:ARSConfig",
        "Augmented Random Search V2-t",
        policy="dirl_cli.algos.nets:MLPPolicy",
    ),
    "td3": LearnerEntry(
        "dirl_cli.algos.td3:learn",
        "dirl_cli.algos.td3:TD3Config",
        "TD3",
        policy="dirl_cli.algos.nets:MLPPolicy",
        arithmetic=1,  # 1: the gradient step written out, oneDNN products (issue 30)
    ),
    "dqn": LearnerEntry(
        "dirl_cli.algos.dqn:learn",
        "dirl_cli.algos.dqn:DQNConfig",
        "Double DQN (Discrete actions)",
        policy="dirl_cli.algos.nets:MLPPolicy",
    ),
}

_MACHINE_STATE = (
    "the policy of a reward-machine method keeps the machine's state (one network input "
    "per machine state, switched by the machine's transitions); dirl cannot export that "
    "machine: evaluate the run with `dirl eval`"
)

METHODS: dict[str, MethodEntry] = {
    "dirl": MethodEntry(
        "dirl_cli.methods.dirl:DiRL", None, "lazy Dijkstra search over the abstract graph",
        colour="C0", folders=("edges", "states", "logs"), budget="episodes_per_edge",
        path=True, export="path",
        graph_note="the search trains only the edges it needs", edge_store=True,
        parallel_edges=True,
    ),
    "qrm": MethodEntry(
        "dirl_cli.methods.reward_machines:QRM",
        "dirl_cli.task.method_config:RMConfig",
        "TD3 on the product with the spec's reward machine",
        colour="C3", budget="env_steps", folders=("policy", "checkpoint"), no_export=_MACHINE_STATE,
        learners=("td3",),
    ),
    "crm": MethodEntry(
        "dirl_cli.methods.reward_machines:CRM",
        "dirl_cli.task.method_config:RMConfig",
        "QRM plus counterfactual experience of every machine state",
        colour="C4", budget="env_steps", folders=("policy", "checkpoint"), no_export=_MACHINE_STATE,
        learners=("td3",),
    ),
    "hrm": MethodEntry(
        "dirl_cli.methods.hrm:HRM",
        "dirl_cli.task.method_config:HRMConfig",
        "options per reward-machine edge (TD3) under a tabular Q controller",
        colour="C5", budget="env_steps", folders=("policy", "checkpoint"), no_export=_MACHINE_STATE,
        learners=("td3",),
    ),
    "ravi": MethodEntry(
        "dirl_cli.methods.ravi:RAVI",
        "dirl_cli.task.method_config:RAVIConfig",
        "abstract value iteration over the graph's regions, ARS options (the reference's ARS)",
        colour="C6", budget="env_steps", folders=("edges", "states", "logs", "ravi"),
        path=True, export="path",
        graph_note="every round trains every edge's option",
        learners=("ars",),
    ),
    "ravi-plus": MethodEntry(
        "dirl_cli.methods.ravi:RAVIPlus",
        "dirl_cli.task.method_config:RAVIPlusConfig",
        "R-avi with the task's ARS and DiRL's stopping rules (stronger than the paper's)",
        colour="C8", budget="env_steps", folders=("edges", "states", "logs", "ravi"),
        path=True, export="path",
        graph_note="every round trains every edge's option (solved ones stop early)",
        learners=("ars",),
    ),
    "spectrl": MethodEntry(
        "dirl_cli.methods.spectrl:Spectrl",
        "dirl_cli.task.method_config:SpectrlConfig",
        "SPECTRL: ARS on the task monitor's shaped reward",
        colour="C1", budget="env_steps", folders=("policy",),
        no_export="a SPECTRL policy switches networks by its task monitor (monitor state "
        "and registers, updated by guarded transitions); dirl cannot export that machine: "
        "evaluate the run with `dirl eval`",
        learners=("ars",),
    ),
    "tltl": MethodEntry(
        "dirl_cli.methods.tltl:Tltl",
        "dirl_cli.task.method_config:TltlConfig",
        "TLTL: ARS on the robustness of the whole rollout",
        colour="C2", budget="env_steps", folders=("policy",), export="network",
        learners=("ars",),
    ),
}  # fmt: skip

DEFAULT_METHOD = "dirl"
"""``train.method`` of a task that names none (and of runs written before methods)."""
BUDGET_REFERENCE = "dirl"
"""The method whose mean env steps ``dirl compare --budget auto:F`` scales by F."""


def learner(name: str) -> LearnerEntry:
    """The registry entry of learner ``name``; an unknown name gets a did-you-mean."""
    try:
        return LEARNERS[name]
    except KeyError:
        raise ConfigError(f"unknown algorithm `{name}`{did_you_mean(name, LEARNERS)}") from None


def method_entry(name: str) -> MethodEntry:
    """The registry entry of method ``name``; an unknown name gets a did-you-mean."""
    if name not in METHODS:
        raise ConfigError(f"unknown method `{name}`{did_you_mean(name, METHODS)}")
    return METHODS[name]


def method(name: str) -> Any:
    """An instance of method ``name`` (a :class:`~dirl_cli.methods.base.Method`)."""
    return method_entry(name).create()
