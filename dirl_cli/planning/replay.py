"""Edge episodes for worlds that cannot restore a state: reach the source by replaying.

DiRL starts the episodes of an edge (u, v) from states the best path to u reached
(:mod:`dirl_cli.methods.dirl`). A simulator that cannot restore such a state (``can_restore``
False; the paper's Limitations section) can still be *driven* there: reset a copy to a
fresh start and run the path policy of that best path until the path is complete. A
:class:`ReplayPrefix` does this for a whole batch; :class:`~dirl_cli.envs.edge.EdgeVecEnv`
calls it in ``reset`` when its task has one, and counts its env steps.

The start rows of a replayed edge are rows the simulator returned from ``get_states``
after earlier successful episodes. When the simulator can say which fresh start a row
came from (``origins(states)``, as :class:`~dirl_cli.envs.gymnasium_env.GymnasiumSim` can:
its rows carry the reset seed), the replay restarts from exactly that start, so in a
world that is deterministic given its seed it reaches exactly the stored state; the
policies are deterministic too. Otherwise it restarts from fresh initial states. Each
edge of the path gets at most ``horizon`` steps, the first may be done at once and the
others need a step, exactly as in training and in
:class:`~dirl_cli.planning.path_policy.PathPolicy`; the earlier edges' safety is not
re-checked. Copies that do not complete the path are reported as not ready: their edge
episode counts as a failure.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from dirl_cli.algos.base import Policy
from dirl_cli.planning.path_policy import PathPolicy
from dirl_cli.predicates import QuantFn


class ReplayPrefix:
    """Drive a batch of ``sim`` into the region the path ``policies``/``targets`` ends in.

    Args:
        sim: The simulator (a VecSim; ``origins`` is used when it has one).
        policies: The edge policies of the path, in order.
        targets: Each edge's target predicate (quantitative function).
        horizon: Step limit of each edge: one for all (the task's ``steps_per_edge``) or
            one per edge of the path (each edge's own, where its route set it).
    """

    def __init__(
        self,
        sim: Any,
        policies: Sequence[Policy],
        targets: Sequence[QuantFn],
        horizon: int | Sequence[int],
    ):
        self.sim = sim
        self.path = PathPolicy(policies, targets, sim.act_dim)
        limits = [int(horizon)] * len(policies) if np.ndim(horizon) == 0 else list(horizon)
        if len(limits) != len(policies):
            raise ValueError(f"{len(limits)} step limits for a path of {len(policies)} edges")
        self.limits = np.asarray(limits, dtype=np.int64)

    def __call__(
        self, states: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray, int]:
        """Replay towards ``states`` (n, state_dim): (observations, ready (n,) bool, env steps)."""
        sim, pp = self.sim, self.path
        n = len(states)
        from dirl_cli.envs.abilities import StateOrigins, get

        origins = get(sim, StateOrigins)
        starts = origins.origins(states) if origins is not None else sim.initial_states(n, rng)
        obs = sim.reset(starts)
        stage, in_stage = pp.start(n)
        pp.advance(obs, stage, in_stage)
        failed = np.zeros(n, dtype=bool)
        steps = 0
        last = max(pp.stages - 1, 0)
        for _ in range(int(self.limits.sum())):
            active = (stage < pp.stages) & ~failed
            if not active.any():
                break
            obs = sim.step(pp.act(obs, stage), active)
            steps += int(active.sum())
            in_stage += active
            pp.advance(obs, stage, in_stage)
            limit = self.limits[np.minimum(stage, last)]
            failed |= (stage < pp.stages) & (in_stage >= limit)
        return obs, stage >= pp.stages, steps
