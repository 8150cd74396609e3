"""What a world may offer beyond stepping, declared: small protocols, and one question.

A consumer never asks which kind a world is; it asks for the ability it needs::

    shaping = abilities.get(bound, RouteShaping)   # the implementation, or None
    if shaping is not None:
        reward = shaping.route_reward(target, safe)

``get`` takes a simulator, a bound task, a task config or an env definition:

* **simulator abilities** (:mod:`dirl_cli.envs.base`: :class:`StateValidity`,
  :class:`StateOrigins`, :class:`ObservedStates`, :class:`ObservationNames`,
  :class:`ObservationBounds`, :class:`DiscreteActions`, :class:`PolicyHead`,
  :class:`PreferredBatch`, :class:`ArrayRows`) are members of the simulator: ``get(sim, A)``
  is the simulator itself when it has them;
* **world abilities** (below) are declared by the env kind: its ``ENV_KINDS`` entry maps
  each ability's name to a factory ``module:attr`` called with the env definition, which
  returns the implementation, or None where this definition does not have it (e.g. a
  gymnasium world that declares no walls). Nothing is imported for a kind until asked.

Which fields of an env definition name code is declared beside the fields themselves
(:func:`code_field`, read by :func:`code_fields`), so the trust check
(:mod:`dirl_cli.run.integrity`) covers any new kind without a table to edit.

No module outside a kind's own package names a kind; ``tests/test_world_seam.py`` checks it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, TypeVar, runtime_checkable

from dirl_cli.core.codefields import CODE, code_field, code_fields
from dirl_cli.envs.base import (
    ArrayRows,
    DiscreteActions,
    ObservationBounds,
    ObservationNames,
    ObservedStates,
    PolicyHead,
    PreferredBatch,
    StateOrigins,
    StateValidity,
)

if TYPE_CHECKING:
    import numpy as np

PredFn = Callable[["np.ndarray"], "np.ndarray"]
"""A quantitative predicate: observations (..., obs_dim) -> values (...), positive inside."""

A = TypeVar("A")


# ---- world abilities: declared per env kind, built from the env definition -------------


@runtime_checkable
class RouteShaping(Protocol):
    """A shaped distance along the route to a region, where the straight way is blocked
    (rooms: through the open doors and around the safe set's boxes)."""

    def route_reward(self, target: PredFn, safe: PredFn | None) -> PredFn | None:
        """The reach value of an edge with this target and safe set, shaped along the
        route: the target's value inside it, lower outside by the detour the route makes;
        None where the route is the straight way everywhere (the target's own value)."""
        ...


@runtime_checkable
class Reachability(Protocol):
    """Whether a region can be reached within a horizon (rooms: closed doors, the safe set
    and the largest step)."""

    def reachable(
        self, target: PredFn, safe: PredFn | None, starts: np.ndarray, horizon: int
    ) -> np.ndarray:
        """Bool (n,): from each start state some route through ``safe`` may reach
        ``target`` within ``horizon`` steps. True where the world cannot tell: only a False
        is a proof."""
        ...


@runtime_checkable
class RouteLength(Protocol):
    """How long the way to a region is, and what stands in it (rooms: the open doors, the
    safe set's boxes): what sets an edge's horizon and names an impossible edge before any
    training."""

    def route_steps(
        self, target: PredFn, safe: PredFn | None, starts: np.ndarray
    ) -> np.ndarray | None:
        """Float (n,): the steps of the largest move the shortest free route through ``safe``
        from each start state to ``target`` takes (inf: no route at all); None where the
        world cannot tell."""
        ...

    def why_unreachable(self, target: PredFn, safe: PredFn | None, starts: np.ndarray) -> str:
        """Why no route leads from any of ``starts`` to ``target`` through ``safe``, in the
        world's words (the closed doors, a safe set that excludes the start); "" when some
        route does or the world cannot tell."""
        ...

    def waypoints(
        self, target: PredFn, safe: PredFn | None, starts: np.ndarray, steps: int
    ) -> list[str] | None:
        """Subgoals that split the route from ``starts`` to ``target`` into legs that each
        fit ``steps`` steps; [] when the route already fits; None when no such split is found.

        The contract DiRL relies on (:mod:`dirl_cli.task.legs` trains each leg as an edge of
        its own when an edge's route exceeds ``ROUTE_FIT x train.steps_per_edge``):

        * each subgoal is the text of a predicate of the world's own atoms (it parses and
          binds with the env kind's predicate registry, as a spec's atoms do), in order;
        * no subgoal is empty, and every state of each lies inside ``safe`` (a subgoal never
          asks for what the edge forbids);
        * :meth:`route_steps` from every state of ``starts`` to the first subgoal, from
          every state of each subgoal to the next, and from the last to ``target``, is at
          most ``ROUTE_FIT x steps`` (:data:`dirl_cli.envs.edge.ROUTE_FIT`) through ``safe``;
        * deterministic: the same arguments give the same subgoals (a run's graph is
          rebuilt from its task wherever it is loaded).

        A trajectory that reaches the subgoals in turn inside ``safe`` and then ``target``
        satisfies the edge, so the split never changes the spec's meaning."""
        ...


@runtime_checkable
class RegionPoints(Protocol):
    """Observations inside a region, where states cannot be drawn (a gymnasium world's states
    are its physics rows): what a route from that region starts from, for the legs."""

    def region_starts(self, region: PredFn, n: int) -> np.ndarray | None:
        """At most ``n`` observation rows (``route_steps`` and ``waypoints`` take them as
        starts) spread over the free points inside ``region``, deterministic; None when no
        free point is inside."""
        ...


@runtime_checkable
class RegionSampling(Protocol):
    """States can be drawn anywhere in the world and the start set is known (R-avi draws
    start states of every region by rejection from these)."""

    def in_start(self, states: np.ndarray) -> np.ndarray:
        """Bool (n,): each state lies in the support of the start distribution."""
        ...

    def uniform_states(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` states drawn uniformly over a box that holds every state of the world."""
        ...


@runtime_checkable
class RegionEmptiness(Protocol):
    """Whether no state satisfies a region, decided before training."""

    def region_empty(self, region: Any, value: PredFn) -> bool | None:
        """True when no state of the world satisfies ``region`` (a spec predicate, bound
        to ``value``), False when some does, None when this world cannot decide it."""
        ...


@runtime_checkable
class EmptinessReason(Protocol):
    """Why a region is empty, in the world's own words (the atom and the bound)."""

    def why_empty(self, region: Any, value: PredFn) -> str | None:
        """Why no state satisfies ``region`` (e.g. "`right_of(10)` is never true within the
        observation space's bounds (x in [-4.8, 4.8])"), or None when not shown empty."""
        ...


@runtime_checkable
class TextMap(Protocol):
    """The world as text (``dirl show``), with a task's regions marked."""

    def text_map(self, task: Any = None, graph: Any = None) -> str:
        """The map; with a task and its graph, the regions marked on it."""
        ...

    def legend(self, task: Any, graph: Any, regions: dict[str, str]) -> str:
        """What the marks mean; ``regions``: vertex label -> its region in words."""
        ...


@runtime_checkable
class WorldPicture(Protocol):
    """The world as a picture (walls included), with a task's regions drawn."""

    def draw(self, out: Path, title: str, task: Any = None, graph: Any = None) -> Path:
        """Save the picture to ``out`` (.png/.svg/.pdf); return ``out``."""
        ...


@runtime_checkable
class TimeScale(Protocol):
    """The world's time scale: how many steps one edge typically needs."""

    def steps_per_edge(self) -> int:
        """Steps per edge rollout that the world's edges need (a default, measured)."""
        ...

    def describe(self) -> str:
        """Where that number comes from, in words (a task whose settings leave
        ``steps_per_edge`` out says it: "CartPole-v1's max_episode_steps, 500, capped at 200")."""
        ...


@runtime_checkable
class ValueBound(Protocol):
    """A bound on every atom's value over the whole world."""

    def atom_bound(self) -> float:
        """B > 0: every atomic predicate's value lies in [-B, B] at every state."""
        ...


SCALE_EPISODES = 16
"""The most rollouts a world's :class:`AtomScales` measure takes, each at most the edge's
horizon: an edge record's env steps may hold that many more (the edge store's bound)."""


@runtime_checkable
class AtomScales(Protocol):
    """How far each atom's value moves in this world, where its atoms may be in different
    units (a gymnasium world: positions beside speeds). An edge whose target mixes atoms of
    spans :data:`~dirl_cli.predicates.balance.MIXED_SCALES` apart is rewarded with its atoms
    in one scale (:mod:`dirl_cli.predicates.balance`)."""

    def scale_rollouts(
        self, sim: Any, steps: int, rng: np.random.Generator
    ) -> tuple[np.ndarray, int]:
        """``(observations, env_steps)``: observation rows of ``sim`` that show how far each
        atom's value moves (its span over them), from at most :data:`SCALE_EPISODES`
        rollouts of at most ``steps`` steps drawn from ``rng``, and the env steps they took."""
        ...


@runtime_checkable
class EdgeAdvice(Protocol):
    """Why an edge failed, in the world's own words (``dirl train``'s diagnosis)."""

    def closest(self, best: float, where: np.ndarray, finals: np.ndarray) -> str:
        """How close fresh rollouts came: ``best``, the best target value; ``where``, the
        observation where it was reached; ``finals``, every rollout's last observation."""
        ...

    def advice(self, bound: Any, edge: Any, starts: np.ndarray) -> list[str]:
        """Lines about the edge from ``starts`` (reachable? how far? what to try?); empty
        when the world has nothing to say."""
        ...


WORLD_ABILITIES: tuple[type, ...] = (
    RouteShaping,
    Reachability,
    RouteLength,
    RegionPoints,
    RegionSampling,
    RegionEmptiness,
    EmptinessReason,
    TextMap,
    WorldPicture,
    TimeScale,
    ValueBound,
    AtomScales,
    EdgeAdvice,
)
"""Abilities an env kind declares in its ``ENV_KINDS`` entry (by class name)."""

SIM_ABILITIES: tuple[type, ...] = (
    StateValidity,
    StateOrigins,
    ObservedStates,
    ObservationNames,
    ObservationBounds,
    DiscreteActions,
    PolicyHead,
    PreferredBatch,
    ArrayRows,
)
"""Abilities a simulator has as members (:mod:`dirl_cli.envs.base`)."""


def reward_scales(subject: Any) -> AtomScales | None:
    """The world's :class:`AtomScales` where an edge's reward may put its atoms in one scale:
    a world that shapes no route (:class:`RouteShaping`; there the reward is the route's);
    None elsewhere."""
    scales = get(subject, AtomScales)
    return scales if scales is not None and get(subject, RouteShaping) is None else None


def has_discrete_actions(sim: Any) -> bool:
    """Whether the simulator's actions are Discrete (:class:`DiscreteActions`): the policy
    scores each action and the simulator takes the best."""
    d = get(sim, DiscreteActions)
    return d is not None and bool(d.discrete)


def _definition(subject: Any) -> Any:
    """The env definition of a bound task, a task config or an env definition; else None."""
    for path in (("task", "env"), ("env",), ()):
        obj = subject
        for name in path:
            obj = getattr(obj, name, None)
        if dataclasses.is_dataclass(obj) and not isinstance(obj, type) and hasattr(obj, "kind"):
            return obj
    return None


def get(subject: Any, ability: type[A]) -> A | None:
    """``subject``'s implementation of ``ability``, or None when it has none.

    A simulator ability: the subject itself when it has the members. A world ability: the
    env kind's declared factory called with the env definition of ``subject`` (a bound
    task, a task config or a definition)."""
    if ability in SIM_ABILITIES:
        return subject if isinstance(subject, ability) else None
    if ability not in WORLD_ABILITIES:
        raise TypeError(f"{ability!r} is not a declared world or simulator ability")
    defn = _definition(subject)
    if defn is None:
        return None
    from dirl_cli.envs.registry import ENV_KINDS, _load

    entry = ENV_KINDS.get(defn.kind)
    ref = None if entry is None else entry.abilities.get(ability.__name__)
    if ref is None:
        return None
    found = _load(ref)(defn)
    if found is not None and not isinstance(found, ability):
        raise TypeError(f"{ref} returned {type(found).__name__}, not a {ability.__name__}")
    return found


def declared(kind: str) -> tuple[str, ...]:
    """The world abilities env kind ``kind`` declares (names), whether or not every one of
    its definitions has them."""
    from dirl_cli.envs.registry import ENV_KINDS

    return tuple(sorted(ENV_KINDS[kind].abilities))


__all__ = [
    "CODE",
    "SCALE_EPISODES",
    "SIM_ABILITIES",
    "WORLD_ABILITIES",
    "AtomScales",
    "DiscreteActions",
    "EdgeAdvice",
    "EmptinessReason",
    "ObservationBounds",
    "ObservationNames",
    "ObservedStates",
    "PolicyHead",
    "PreferredBatch",
    "Reachability",
    "RegionEmptiness",
    "RegionSampling",
    "RouteLength",
    "RouteShaping",
    "StateOrigins",
    "StateValidity",
    "TextMap",
    "TimeScale",
    "ValueBound",
    "WorldPicture",
    "code_field",
    "code_fields",
    "declared",
    "get",
    "reward_scales",
]
