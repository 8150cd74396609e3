"""The simulator seam every world implements (no gymnasium, no torch here).

A :class:`VecSim` steps a batch of ``n`` independent copies of a world in lockstep. Its
*state* is everything needed to restore a copy exactly (the paper's Assumption 1) as a
flat float64 vector; its *observation* is what policies and predicates see. For the rooms
world both are the 2-D position; for Fetch the state is MuJoCo's integration state plus
the goal, and the observation is the 31 values of the original code's Fetch observation.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class VecSim(Protocol):
    """A batch of copies of one world, stepped together."""

    obs_dim: int
    act_dim: int
    state_dim: int
    act_low: np.ndarray  # (act_dim,)
    act_high: np.ndarray  # (act_dim,)
    can_restore: bool  # True when reset(states) may take any previously observed state

    def initial_states(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` states drawn from the world's start distribution, shape (n, state_dim)."""
        ...

    def reset(self, states: np.ndarray) -> np.ndarray:
        """Put the batch into ``states`` (n, state_dim); return observations (n, obs_dim)."""
        ...

    def step(self, actions: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        """Advance the copies where ``active`` (bool (n,), default all) by ``actions``
        (n, act_dim), clipped to the action bounds; return all observations (n, obs_dim).
        Inactive copies keep their state."""
        ...

    def get_states(self) -> np.ndarray:
        """The current states of the batch, shape (n, state_dim), restorable by reset."""
        ...

    def close(self) -> None:
        """Release simulator resources."""
        ...


# What a simulator may offer beyond stepping. Each is a small protocol a simulator
# implements by having the member; a consumer asks with ``abilities.get(sim, Ability)``
# (:mod:`dirl_cli.envs.abilities`), which gives the simulator itself or None, never a guess.


@runtime_checkable
class StateValidity(Protocol):
    """It can say which states lie inside the world (saved runs are checked with it)."""

    def states_valid(self, states: np.ndarray) -> np.ndarray:
        """Bool (n,): each state of ``states`` (n, state_dim) is a point of the world."""
        ...


@runtime_checkable
class StateOrigins(Protocol):
    """Its states cannot be restored, only replayed to: it says where each was reached from."""

    def origins(self, states: np.ndarray) -> np.ndarray:
        """The start states (n, state_dim) from which replaying reaches ``states``."""
        ...


@runtime_checkable
class ObservedStates(Protocol):
    """Its observation is its state (a saved state can be judged by the predicates)."""

    states_observed: bool


@runtime_checkable
class ObservationNames(Protocol):
    """It names its observation coordinates (exported beside a policy)."""

    obs_names: tuple[str, ...] | None


@runtime_checkable
class ObservationBounds(Protocol):
    """It declares bounds of its observation coordinates (a gymnasium observation space)."""

    obs_bounds: tuple[np.ndarray, np.ndarray]
    """``(low, high)``, each (obs_dim,); infinite where a coordinate is unbounded."""


@runtime_checkable
class DiscreteActions(Protocol):
    """Its actions may be discrete: a policy scores each action and the best one is taken."""

    discrete: bool


@runtime_checkable
class PolicyHead(Protocol):
    """It asks for a policy head other than a box (:data:`dirl_cli.algos.nets.HEADS`)."""

    policy_head: str


@runtime_checkable
class ArrayRows(Protocol):
    """Its episodes are rows of arrays it steps at once, no env instance per row: a batch of
    any size costs only its rows' memory (so a learner may stack several batches)."""

    array_rows: bool


@runtime_checkable
class PreferredBatch(Protocol):
    """It runs best in batches of a given size (a pool of env copies: no swapping)."""

    preferred_batch: int | None
