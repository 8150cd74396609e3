"""The settings a task gets for what its file leaves out: the best measured ones, per world.

A task file with only ``env:`` and ``spec:`` trains with :data:`TRAIN` of its env kind and
the learner settings of :data:`LEARNER`; keys the file gives win, one by one. The numbers
come from docs/benchmarks.md (the shipped task files set the same values, so their results
do not depend on this table). The paper's own values, where they differ, are kept in
:data:`PAPER` for reference; set them in a task file to reproduce the paper exactly.

Pure data: no numpy, torch or gymnasium.
"""

from __future__ import annotations

import copy
from typing import Any

TRAIN: dict[str, dict[str, Any]] = {
    # 9 and 16 rooms: every shipped rooms task and the benchmark grid (k = 30000 is a cap:
    # ARS stops an edge once it is solved)
    "rooms": {"algo": "ars", "episodes_per_edge": 30000, "steps_per_edge": 21, "estimate_episodes": 500},
    # Fetch: TD3 at the paper's largest k, 40-step edges, 1000-rollout estimates (the shipped
    # Fetch tasks; PickAndPlace 0.983, PickAndPlaceStatic 0.973 at k = 4000)
    "fetch": {"algo": "td3", "episodes_per_edge": 4000, "steps_per_edge": 40, "estimate_episodes": 1000},
}
"""Env kind -> ``train:`` settings. A ``kind: gymnasium`` world has none measured, so it gets
the plain :class:`~dirl_cli.config.TrainConfig` defaults."""

LEARNER: dict[tuple[str, str], dict[str, Any]] = {
    # the obstacle edge of 9 rooms, 24 seeds: 24/24 solved within 30000 episodes at 1.0,
    # 19/24 at the paper's 0.3, with ~3x fewer iterations (docs/benchmarks.md)
    ("rooms", "ars"): {"step_size": 1.0, "directions": 30, "top": 15, "noise": 0.05},
    # TD3Config's own defaults are the measured Fetch settings
    ("fetch", "td3"): {},
}
"""(env kind, learner) -> settings of ``train.<learner>``."""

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
    out = copy.deepcopy(TRAIN.get(kind, {}))
    out.update(train)
    algo = out.get("algo", "ars")
    learner = LEARNER.get((kind, algo)) if isinstance(algo, str) else None
    if learner:
        given = train.get(algo)
        if given is None or isinstance(given, dict):
            out[algo] = {**learner, **(given or {})}
    return out
