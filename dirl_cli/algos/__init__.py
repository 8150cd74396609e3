"""Learners: each trains one policy for one reward (an :class:`~dirl_cli.envs.edge.EdgeTask`).

A learner is one file ``algos/NAME.py`` with

* ``learn(task, cfg, rng, callback=None, episodes=...) -> LearnResult``
  (:class:`~dirl_cli.algos.base.Learner`; ``episodes`` is the budget,
  ``train.episodes_per_edge``), and
* a config dataclass whose fields declare their ranges (:mod:`dirl_cli.files.dataclass_yaml`),

plus one line in :data:`dirl_cli.core.registry.LEARNERS`, which imports it only when that
learner is used (``import dirl_cli`` stays free of torch). A task file selects it with
``train.algo: NAME`` and configures it with ``train.NAME: {...}``; ``config.load_task``
fills and checks that section.
"""

from dirl_cli.core.registry import LEARNERS, LearnerEntry, learner

__all__ = ["LEARNERS", "LearnerEntry", "learner"]
