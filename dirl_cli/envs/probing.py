"""Random rollouts of a world: what ``dirl probe`` reports and what a world's
:class:`~dirl_cli.envs.abilities.AtomScales` measures.

From the world's start distribution, ``episodes`` rollouts of uniformly random actions
(Discrete: a uniformly random action, as the policy's scores are drawn uniformly and the
simulator takes the best) of at most ``steps`` steps each.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def random_rollouts(
    sim: Any, episodes: int, steps: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, int]:
    """``(observations, lengths, env_steps)``: every observation seen (the start ones
    included; rows of (m, obs_dim)), how many steps each rollout took before the env ended
    it (``steps``: never), and the env steps taken."""
    states = sim.initial_states(episodes, rng)
    obs = sim.reset(states)
    seen = [np.asarray(obs, dtype=np.float64).copy()]
    lengths = np.full(episodes, steps, dtype=np.int64)
    alive = np.ones(episodes, dtype=bool)
    env_steps = 0
    for t in range(steps):
        a = rng.uniform(sim.act_low, sim.act_high, size=(episodes, sim.act_dim))
        new = sim.step(a, alive)
        env_steps += int(alive.sum())
        ended = _ended(sim, alive)
        lengths[alive & ended] = t + 1
        seen.append(np.asarray(new, dtype=np.float64)[alive | ended].copy())
        alive &= ~ended
        if not alive.any():
            break
    return np.concatenate(seen), lengths, env_steps


def span(values: np.ndarray) -> float:
    """The greatest less the least finite value; 0.0 where none is finite."""
    finite = values[np.isfinite(values)]
    return float(finite.max() - finite.min()) if finite.size else 0.0


def value_spans(fns: dict[Any, Any], obs: np.ndarray) -> dict[Any, float]:
    """Each function's :func:`span` over the rows ``obs``."""
    return {key: span(np.asarray(fn(obs), dtype=np.float64)) for key, fn in fns.items()}


def _ended(sim: Any, alive: np.ndarray) -> np.ndarray:
    """Which copies the env has ended (terminated or truncated); none where the simulator
    does not say."""
    ended = getattr(sim, "ended", None)
    if ended is None:
        return np.zeros_like(alive)
    return np.asarray(ended, dtype=bool)
