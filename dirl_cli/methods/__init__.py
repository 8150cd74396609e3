"""Methods: a specification -> learning problems -> a final policy. One registry.

A *method* decides which learning problems a spec poses and how their policies combine
(DiRL: one problem per edge of the abstract graph, chosen by a lazy Dijkstra search, and
a path policy). A *learner* (:mod:`dirl_cli.algos`) solves one problem. Methods are
looked up by name in :data:`METHODS` (``train.method:`` in a task file, ``dirl train
--method``), imported only when used.

Adding a method (SPECTRL, TLTL, QRM/CRM/HRM, R-avi ...) is one file ``methods/NAME.py``
defining a class that satisfies :class:`~dirl_cli.methods.base.Method`, and one line here.
Its settings, if it has any, are a config dataclass (``train.NAME: {...}`` in a task file)
whose fields declare their ranges with :mod:`dirl_cli.checks`; ``config.load_task`` fills
and checks it, and the method reads it as ``ctx.task.method_config``.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import import_module
from typing import Any

from dirl_cli.errors import ConfigError, did_you_mean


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


METHODS: dict[str, MethodEntry] = {
    "dirl": MethodEntry(
        "dirl_cli.methods.dirl:DiRL", None, "lazy Dijkstra search over the abstract graph"
    ),
    "qrm": MethodEntry(
        "dirl_cli.methods.reward_machines:QRM",
        "dirl_cli.methods.product:RMConfig",
        "TD3 on the product with the spec's reward machine",
    ),
    "crm": MethodEntry(
        "dirl_cli.methods.reward_machines:CRM",
        "dirl_cli.methods.product:RMConfig",
        "QRM plus counterfactual experience of every machine state",
    ),
    "hrm": MethodEntry(
        "dirl_cli.methods.hrm:HRM",
        "dirl_cli.methods.hrm:HRMConfig",
        "options per reward-machine edge (TD3) under a tabular Q controller",
    ),
    "ravi": MethodEntry(
        "dirl_cli.methods.ravi:RAVI",
        "dirl_cli.methods.ravi:RAVIConfig",
        "abstract value iteration over the graph's regions, ARS options",
    ),
}


def _load(ref: str) -> Any:
    module, _, attr = ref.partition(":")
    return getattr(import_module(module), attr)


def method(name: str) -> Any:
    """An instance of method ``name``; an unknown name gets a did-you-mean."""
    if name not in METHODS:
        raise ConfigError(f"unknown method `{name}`{did_you_mean(name, METHODS)}")
    return METHODS[name].create()
