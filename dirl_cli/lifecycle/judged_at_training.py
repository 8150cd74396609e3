"""``dirl eval`` reusing the rollouts DiRL judged at the end of training.

A complete DiRL run's last ``curve.jsonl`` row is its path policy judged on the task's
``eval.episodes`` rollouts of the eval horizon, drawn from ``dirl eval --seed 0``'s stream
(``eval_seed``), with the stage each rollout reached (``stage_reached``, a histogram).
When ``dirl eval`` asks for exactly that (same episodes, horizon and seed; the policy
cannot have changed: the run's files are checked against their hashes), the row is the
answer, and nothing is rolled out again. The row is checked for consistency first; a row
that does not add up is ignored (the rollouts are then drawn).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dirl_cli.run.run import Run


def reused(run: Any, episodes: int, seed: int, horizon: int) -> Any | None:
    """The :class:`~dirl_cli.lifecycle.evaluate.EvalResult` judged at training when it is the one
    asked for, else None."""
    from dirl_cli.lifecycle.evaluate import EvalResult

    m = run.record
    if not m.complete or m.method != "dirl" or not m.path_edges:
        return None
    row = Run(run.run_dir).last_curve_row()
    if row is None or row.get("eval_seed") != seed:
        return None
    if row.get("episodes") != episodes or row.get("horizon") != horizon:
        return None
    counts = row.get("stage_reached")
    if (
        not isinstance(counts, list)
        or len(counts) != len(m.path_edges) + 1
        or not all(isinstance(c, int) and not isinstance(c, bool) and c >= 0 for c in counts)
        or sum(counts) != episodes
        or row.get("env_steps") != m.total_env_steps
    ):
        return None
    success = row.get("success")
    if not isinstance(success, int | float):
        return None
    wins = round(success * episodes)
    if abs(wins - success * episodes) > 1e-6 or not 0 <= wins <= counts[-1]:
        return None  # a rollout that satisfies the spec has completed the path
    reached = np.repeat(np.arange(len(counts)), counts)
    res = EvalResult(
        episodes=episodes, successes=wins, horizon=horizon, seed=seed, stage_reached=reached
    )
    res.extra["reused"] = True
    return res
