"""Learners: each trains one policy for one reward (an :class:`~dirl_cli.envs.edge.EdgeTask`).

One registry, :data:`LEARNERS`: name -> where its ``learn`` function and its config
dataclass live, imported only when that learner is used (``import dirl_cli`` stays free
of torch). Adding a learner is one file ``algos/NAME.py`` with

* ``learn(task, cfg, rng, callback=None, episodes=...) -> LearnResult``
  (:class:`~dirl_cli.algos.base.Learner`; ``episodes`` is the budget,
  ``train.episodes_per_edge``), and
* a config dataclass whose fields declare their ranges (:mod:`dirl_cli.checks`),

plus one line here. A task file selects it with ``train.algo: NAME`` and configures it
with ``train.NAME: {...}``; ``config.load_task`` fills and checks that section.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import import_module
from typing import Any

from dirl_cli.algos.base import Learner
from dirl_cli.errors import ConfigError, did_you_mean


@dataclass(frozen=True)
class LearnerEntry:
    """Where a learner lives: ``module:attr`` of its learn function and config class."""

    learn: str
    config: str
    summary: str

    def learn_fn(self) -> Learner:
        """The learner's ``learn`` function (imports its module)."""
        return _load(self.learn)

    def config_class(self) -> type:
        return _load(self.config)


LEARNERS: dict[str, LearnerEntry] = {
    "ars": LearnerEntry(
        "dirl_cli.algos.ars:learn", "dirl_cli.algos.ars:ARSConfig", "Augmented Random Search V2-t"
    ),
    "td3": LearnerEntry("dirl_cli.algos.td3:learn", "dirl_cli.algos.td3:TD3Config", "TD3"),
}


def _load(ref: str) -> Any:
    module, _, attr = ref.partition(":")
    return getattr(import_module(module), attr)


def learner(name: str) -> LearnerEntry:
    """The registry entry of learner ``name``; an unknown name gets a did-you-mean."""
    try:
        return LEARNERS[name]
    except KeyError:
        raise ConfigError(f"unknown algorithm `{name}`{did_you_mean(name, LEARNERS)}") from None
