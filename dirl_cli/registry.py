"""The two registries: learners and methods, by name, imported only when used.

A *learner* (:mod:`dirl_cli.algos`) trains one policy for one reward (ARS, TD3). A
*method* (:mod:`dirl_cli.methods`) turns a specification into learning problems and a
final policy (DiRL's lazy search over the abstract graph; the baselines). Both tables live
here, below ``config`` and ``bind`` in the layering, because ``config.load_task`` needs
them to fill and check ``train.<learner>`` and ``train.<method>`` sections, while the
learners and methods themselves sit above the binding layer.

Adding a learner is one file ``algos/NAME.py`` (a ``learn`` function, see
:class:`~dirl_cli.algos.base.Learner`, and a config dataclass whose fields declare their
ranges with :mod:`dirl_cli.checks`) plus one line in :data:`LEARNERS`. Adding a method is
one file ``methods/NAME.py`` (a class satisfying :class:`~dirl_cli.methods.base.Method`,
and optionally a config dataclass) plus one line in :data:`METHODS`.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import import_module
from typing import Any

from dirl_cli.errors import ConfigError, did_you_mean


def _load(ref: str) -> Any:
    module, _, attr = ref.partition(":")
    return getattr(import_module(module), attr)


@dataclass(frozen=True)
class LearnerEntry:
    """Where a learner lives: ``module:attr`` of its learn function and config class."""

    learn: str
    config: str
    summary: str

    def learn_fn(self) -> Any:
        """The learner's ``learn`` function (imports its module)."""
        return _load(self.learn)

    def config_class(self) -> type:
        return _load(self.config)


@dataclass(frozen=True)
class MethodEntry:
    """Where a method lives: ``module:Class`` and its config dataclass (None: no settings)."""

    cls: str
    config: str | None
    summary: str

    def create(self) -> Any:
        """An instance of the method (imports its module)."""
        return _load(self.cls)()

    def config_class(self) -> type | None:
        return None if self.config is None else _load(self.config)


LEARNERS: dict[str, LearnerEntry] = {
    "ars": LearnerEntry(
        "dirl_cli.algos.ars:learn", "dirl_cli.algos.ars:ARSConfig", "Augmented Random Search V2-t"
    ),
    "td3": LearnerEntry("dirl_cli.algos.td3:learn", "dirl_cli.algos.td3:TD3Config", "TD3"),
}

METHODS: dict[str, MethodEntry] = {
    "dirl": MethodEntry(
        "dirl_cli.methods.dirl:DiRL", None, "lazy Dijkstra search over the abstract graph"
    ),
    "qrm": MethodEntry(
        "dirl_cli.methods.reward_machines:QRM",
        "dirl_cli.method_config:RMConfig",
        "TD3 on the product with the spec's reward machine",
    ),
    "crm": MethodEntry(
        "dirl_cli.methods.reward_machines:CRM",
        "dirl_cli.method_config:RMConfig",
        "QRM plus counterfactual experience of every machine state",
    ),
    "hrm": MethodEntry(
        "dirl_cli.methods.hrm:HRM",
        "dirl_cli.method_config:HRMConfig",
        "options per reward-machine edge (TD3) under a tabular Q controller",
    ),
    "ravi": MethodEntry(
        "dirl_cli.methods.ravi:RAVI",
        "dirl_cli.method_config:RAVIConfig",
        "abstract value iteration over the graph's regions, ARS options",
    ),
    "spectrl": MethodEntry(
        "dirl_cli.methods.spectrl:Spectrl",
        "dirl_cli.method_config:SpectrlConfig",
        "SPECTRL: ARS on the task monitor's shaped reward",
    ),
    "tltl": MethodEntry(
        "dirl_cli.methods.tltl:Tltl",
        "dirl_cli.method_config:TltlConfig",
        "TLTL: ARS on the robustness of the whole rollout",
    ),
}


def learner(name: str) -> LearnerEntry:
    """The registry entry of learner ``name``; an unknown name gets a did-you-mean."""
    try:
        return LEARNERS[name]
    except KeyError:
        raise ConfigError(f"unknown algorithm `{name}`{did_you_mean(name, LEARNERS)}") from None


def method(name: str) -> Any:
    """An instance of method ``name``; an unknown name gets a did-you-mean."""
    if name not in METHODS:
        raise ConfigError(f"unknown method `{name}`{did_you_mean(name, METHODS)}")
    return METHODS[name].create()
