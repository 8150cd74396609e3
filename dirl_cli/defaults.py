"""The settings a task gets for what its file leaves out: the best measured ones, per world.

A task file with only ``env:`` and ``spec:`` trains with the ``train`` and ``learners``
settings of its env kind (:data:`dirl_cli.envs.registry.ENV_KINDS`); keys the file gives
win, one by one. The numbers come from docs/benchmarks.md (the shipped task files set the
same values, so their results do not depend on the table). The paper's own values, where
they differ, are kept in each entry's ``paper`` for reference; set them in a task file to
reproduce the paper exactly.
"""

from __future__ import annotations

import copy
from typing import Any

from dirl_cli.envs.registry import ENV_KINDS


def with_defaults(kind: str, train: Any) -> Any:
    """The ``train:`` section of a task file with the measured defaults of ``kind`` under it.

    Anything that is not a mapping is returned as it is, for the loader to report.
    """
    if train is None:
        train = {}
    if not isinstance(train, dict):
        return train
    measured = ENV_KINDS.get(kind)
    out = copy.deepcopy(measured.train) if measured else {}
    out.update(train)
    algo = out.get("algo", "ars")
    learner = measured.learners.get(algo) if measured and isinstance(algo, str) else None
    if learner:
        given = train.get(algo)
        if given is None or isinstance(given, dict):
            out[algo] = {**learner, **(given or {})}
    return out
