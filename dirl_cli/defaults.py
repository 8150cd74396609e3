"""The settings a task gets for what its file leaves out: the best measured ones, per world.

A task file with only ``env:`` and ``spec:`` trains with the ``train`` and ``learners``
settings of its env kind (:data:`dirl_cli.envs.registry.ENV_KINDS`); keys the file gives
win, one by one. The numbers come from docs/benchmarks.md (the shipped task files set the
same values, so their results do not depend on the table). The paper's own values, where
they differ, are kept in :data:`PAPER` for reference; set them in a task file to reproduce
the paper exactly.
"""

from __future__ import annotations

import copy
from typing import Any

from dirl_cli.envs.registry import ENV_KINDS

PAPER: dict[str, dict[str, Any]] = {
    "rooms": {
        "algo": "ars",
        "steps_per_edge": 20,  # its code runs 21
        "ars": {"step_size": 0.3, "directions": 30, "top": 15, "noise": 0.05},
        "episodes_per_edge": "3000..30000 (9 rooms), 6000..72000 (16 rooms)",
    },
    "fetch": {"algo": "td3", "episodes_per_edge": "1000, 2000, 4000"},
}
"""The DiRL paper's settings, for reference only (never applied)."""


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
