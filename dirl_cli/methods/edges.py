"""One DiRL edge as a learning problem: its task, random streams, training and estimate.

Shared by the search (:mod:`dirl_cli.methods.dirl`) and its worker processes
(:mod:`dirl_cli.methods.parallel`): :func:`train_edge` depends only on the bound task, the
edge and its start states (random streams from the edge's key, :func:`edge_key`), so it
gives the same result in any process, in any order and in any spec that has the edge.
:func:`train_once` asks the edge store (:mod:`dirl_cli.store`) first. Also the one place a
run's edge policies and states are loaded (:func:`load_edge_policy`, :func:`load_edge_states`).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dirl_cli.algos.base import IterationUnit, StopReason, StopRule
from dirl_cli.core.errors import CheckpointError
from dirl_cli.core.registry import learner
from dirl_cli.envs.abilities import (
    ObservationBounds,
    ObservedStates,
    Reachability,
    RegionEmptiness,
    RouteLength,
    RouteShaping,
    get,
    has_discrete_actions,
    reward_scales,
)
from dirl_cli.envs.edge import REWARD_CLIP, EdgeTask, horizon_for, roll_out
from dirl_cli.envs.gym_emptiness import region_program
from dirl_cli.graph import Always, Edge
from dirl_cli.predicates import balance
from dirl_cli.predicates.intervals import bounds
from dirl_cli.run import checkpoint as ck
from dirl_cli.run.integrity import check_policy, check_states
from dirl_cli.run.record import EdgeRecord
from dirl_cli.run.tensorcheck import check_tensors
from dirl_cli.spec.ast import Const, atoms
from dirl_cli.spec.printer import to_text
from dirl_cli.store import EdgeKey, EdgeStore, StoredEdge, key_words, make_key
from dirl_cli.task.starts import edge_ground

if TYPE_CHECKING:  # annotations only: a method module never imports the binding layer
    from dirl_cli.task.bind import Bound


def edge_rng(key: EdgeKey, purpose: int) -> np.random.Generator:
    """Independent, order-free random streams: the edge's key (its first attempt's, as if
    the world restored states) and ``purpose``; the seed is one of the key's inputs."""
    return np.random.default_rng([*key_words(key.stream), purpose])


TRAIN_SETTINGS = (
    "episodes_per_edge",
    "steps_per_edge",
    "estimate_episodes",
    "violation_penalty",
    "route_reward",
)
"""``train.*`` settings that change how an edge's first attempt is trained or estimated
(every setting of the learner, ``train.<algo>``, does too). Not ``edge_retries``: it only
decides whether to retry, and a retry's key has its attempt and budget; ``route_reward``
counts only in worlds that can shape a route (:func:`route_reward`)."""
STREAM_CONSTANTS = {"edge_retries": 2, "route_reward": True}
"""Values the random streams derive from in place of settings that are not in the key
(``edge_retries``; ``route_reward`` where the world cannot shape a route): the values those streams had when the
settings were part of the key, so the results of a default task stay what they were."""


def edge_key(
    b: Bound,
    edge: Edge,
    start: list[EdgeKey],
    world: str,
    batch: int | None = None,
    stream_world: str | None = None,
    horizon: int | None = None,
) -> EdgeKey:
    """The key of ``edge`` started from the states the path of edges keyed ``start`` reached
    (none: the initial distribution) in the world of identity digest ``world``: its
    canonical target and safety, the learner and its settings, the train settings that
    change an edge (:data:`TRAIN_SETTINGS`, and ``violation_worst`` where it is on and the
    edge has a safe set to break), the estimate's batch and the seed. Its random
    streams come from the same inputs with ``stream_world`` (the world's identity as if it
    restored states; default ``world``) and the start edges' streams: a replay-mode run
    learns what a restore-mode run of the same world learns, in records of its own.
    ``horizon``: the edge's own step limit (:func:`edge_horizon`), in place of
    ``train.steps_per_edge``, so that an edge keeps its key wherever the two agree."""
    from dirl_cli.files.dataclass_yaml import key_plain
    from dirl_cli.store import EDGE_VERSION, FORMAT

    cfg, task = b.task.train, b.task
    inputs = {
        "format": FORMAT,
        "edge_version": EDGE_VERSION,
        "world": world,
        "target": to_text(b.graph.target(edge)),
        "safety": edge.safety.text(),
        "start": [k.key for k in start],
        "learner": {"name": cfg.algo, "settings": key_plain(task.learner)},
        "train": {k: getattr(cfg, k) for k in TRAIN_SETTINGS},
        "estimate_batch": batch,
        "seed": task.seed,
    }
    if get(task.env, RouteShaping) is None:  # a world that cannot shape: no input
        del inputs["train"]["route_reward"]
    if can_violate(edge) and charges_worst(b):  # an input only where it changes the reward
        inputs["train"]["violation_worst"] = True
    if horizon is not None:
        inputs["train"]["steps_per_edge"] = horizon
    streams = {**inputs, "world": stream_world or world, "start": [k.stream for k in start],
               "train": {**STREAM_CONSTANTS, **inputs["train"]}}  # fmt: skip
    inputs["learner"] = with_arithmetic(inputs["learner"])  # the key's only: the streams stay
    if may_balance(b, edge):  # the key's only: where the atoms' scales agree, the same run
        inputs["train"] = {**inputs["train"], "balance_atoms": balance.MIXED_SCALES}
    return make_key(inputs, streams, all(k.storable for k in start))


def with_arithmetic(taught: dict[str, Any]) -> dict[str, Any]:
    """A key's learner input (its ``name`` and ``settings``) with, from 1 on, the learner's
    ``arithmetic`` (:class:`~dirl_cli.core.registry.LearnerEntry`; never a stream input)."""
    arithmetic = learner(taught["name"]).arithmetic
    return {**taught, "arithmetic": arithmetic} if arithmetic else taught


def edge_task(
    bound: Bound,
    edge: Edge,
    start_states: np.ndarray,
    horizon: int | None = None,
    *,
    balance_atoms: bool = True,
) -> EdgeTask:
    """The learning problem of one edge: reach its target from ``start_states``, safely, in
    ``horizon`` steps (default: :func:`edge_horizon`). ``balance_atoms``: reward a target
    whose atoms are in different units with them in one scale (:func:`balanced_reward`;
    its rollouts are counted in ``probe_env_steps``); False for a task only rolled out,
    never trained (the failure diagnosis)."""
    cfg = bound.task.train
    target, safe_first, safe_second = _edge_fns(bound, edge)
    if horizon is None:
        horizon = edge_horizon(bound, edge, start_states)
    shaped = route_reward(bound, target, safe_first, safe_second)
    scaled, scale, probe_steps = (
        balanced_reward(bound, edge, horizon)
        if shaped is None and balance_atoms
        else (None, None, 0)
    )
    return EdgeTask(
        sim=bound.sim,
        start_states=start_states,
        target=target,
        safe_first=safe_first,
        safe_second=safe_second,
        reach_reward=shaped if scaled is None else scaled,
        horizon=horizon,
        needs_step=edge.src != bound.graph.initial,
        violation_penalty=cfg.violation_penalty,
        violation_floor=(
            violation_floor(bound, edge, shaped, scale) if charges_worst(bound) else None
        ),
        name=edge.key,
        probe_env_steps=probe_steps,
    )


SCALE_STREAM = 7_151
"""The first word of the random stream of the rollouts that measure atom scales (the task's
seed is the second): every edge of a run sees the same rollouts."""


def may_balance(bound: Bound, edge: Edge) -> bool:
    """Whether ``edge``'s reward may put its target's atoms in one scale: the world measures
    its atoms' scales and shapes no route (:func:`~dirl_cli.envs.abilities.reward_scales`),
    and the target has an and/or of two atoms or more (:func:`balance.may_balance`)."""
    return reward_scales(bound.task.env) is not None and balance.may_balance(
        bound.graph.target(edge)
    )


def balanced_reward(bound: Bound, edge: Edge, horizon: int) -> tuple[Any, dict | None, int]:
    """``(reach reward, factors, env steps)``: the edge's target with its atoms in one scale
    (:mod:`dirl_cli.predicates.balance`) where their spans, measured by the world
    (:class:`~dirl_cli.envs.abilities.AtomScales`, in rollouts of ``horizon`` steps), are
    :data:`~dirl_cli.predicates.balance.MIXED_SCALES` apart or more, else None (the
    target's own value), each atom's factor (None likewise), and the env steps of those
    rollouts. Each try of the edge rolls them out itself, from one stream
    (:data:`SCALE_STREAM` and the seed), so its spans, reward and env steps are the same in
    any process and order."""
    scales = reward_scales(bound.task.env)
    pred = bound.graph.target(edge)
    if scales is None or not balance.may_balance(pred):
        return None, None, 0
    from dirl_cli.envs.probing import value_spans

    rng = np.random.default_rng([SCALE_STREAM, bound.task.seed])
    seen, steps = scales.scale_rollouts(bound.sim, horizon, rng)
    k = balance.factors(pred, value_spans({a: bound.fns[a] for a in set(atoms(pred))}, seen))
    return (None if k is None else balance.balanced(pred, bound.fns, k)), k, steps


def _safe_preds(edge: Edge) -> tuple:
    s = edge.safety
    return (s.pred,) if isinstance(s, Always) else (s.first, s.second)


def can_violate(edge: Edge) -> bool:
    """False for an edge whose safety is ``true`` (nothing to violate)."""
    return not all(isinstance(p, Const) and p.value for p in _safe_preds(edge))


def charges_worst(bound: Bound) -> bool:
    """``train.violation_worst``; where it is None, whether the world's actions are
    Discrete (:func:`~dirl_cli.envs.abilities.has_discrete_actions`)."""
    worst = bound.task.train.violation_worst
    if worst is not None:
        return bool(worst)
    return has_discrete_actions(bound.sim)


def violation_floor(
    bound: Bound, edge: Edge, shaped: Any = None, scale: dict | None = None
) -> float:
    """The least reward one step of ``edge`` can earn (``train.violation_worst``): the
    lowest value of its target plus min(0, the lowest value of its safe set's parts), each
    over the observation space's bounds (the simulator's :class:`ObservationBounds`;
    interval arithmetic, :mod:`dirl_cli.predicates.intervals`, sound) and never below
    -``REWARD_CLIP``, where every predicate value is clipped; -``REWARD_CLIP`` for a part
    whose value is not a program, an unbounded one, or a reach reward ``shaped`` along a
    route. A reach reward with the target's atoms in one ``scale`` (atom -> factor,
    :mod:`dirl_cli.predicates.balance`) is bounded from its atoms' bounds, each times its
    factor (:func:`~dirl_cli.predicates.balance.balanced_interval`)."""
    sim = bound.sim
    box = get(sim, ObservationBounds)

    def lowest(pred) -> float:
        expr = None if box is None else region_program(pred, bound.fns, sim.obs_dim)
        if expr is None:
            return -REWARD_CLIP
        low, high = box.obs_bounds
        return float(np.clip(bounds(expr, low, high)[0], -REWARD_CLIP, REWARD_CLIP))

    target = bound.graph.target(edge)
    if shaped is not None:
        reach = -REWARD_CLIP
    elif scale is None:
        reach = lowest(target)
    else:
        reach = scaled_lowest(bound, target, scale, box)
    return reach + min(0.0, *(lowest(p) for p in _safe_preds(edge)))


def scaled_lowest(bound: Bound, target: Any, scale: dict, box: Any) -> float:
    """The least value of ``target`` with its atoms in ``scale`` over the observation
    space's bounds (``box``), clipped as every predicate value is; -``REWARD_CLIP`` where an
    atom's value is not a program or the space is unbounded."""
    if box is None:
        return -REWARD_CLIP
    low, high = box.obs_bounds
    interval = {}
    for a in set(atoms(target)):
        expr = region_program(a, bound.fns, bound.sim.obs_dim)
        interval[a] = (-np.inf, np.inf) if expr is None else bounds(expr, low, high)
    lo, _ = balance.balanced_interval(target, interval, scale)
    return float(np.clip(lo, -REWARD_CLIP, REWARD_CLIP))


def _edge_fns(bound: Bound, edge: Edge):
    """(target, first safe part, second safe part or None) of ``edge``, bound."""
    s = edge.safety
    first, second = (s.pred, None) if isinstance(s, Always) else (s.first, s.second)
    target = bound.pred_fn(bound.graph.target(edge))
    return target, bound.pred_fn(first), None if second is None else bound.pred_fn(second)


def route_need(bound: Bound, edge: Edge, starts: np.ndarray) -> float | None:
    """The most steps, at full speed, that the shortest route through the edge's safe set
    takes from any of ``starts`` that has one (the world's :class:`RouteLength`); inf when
    none has one; None where the world cannot tell."""
    routes = get(bound, RouteLength)
    if routes is None:
        return None
    target, safe = edge_ground(bound, edge)
    need = routes.route_steps(target, safe, starts)
    if need is None:
        return None
    need = np.asarray(need, dtype=np.float64)
    finite = need[np.isfinite(need)]
    return float(finite.max()) if len(finite) else float("inf")


def edge_horizon(bound: Bound, edge: Edge, starts: np.ndarray) -> int:
    """The edge's step limit: ``train.steps_per_edge``, or with ``train.route_horizon`` where
    the world knows its routes, what the route from ``starts`` needs (:func:`horizon_for`)."""
    cfg = bound.task.train
    if not cfg.route_horizon:
        return cfg.steps_per_edge
    need = route_need(bound, edge, starts)
    return cfg.steps_per_edge if need is None else horizon_for(need, cfg.steps_per_edge)


def route_reward(bound: Bound, target, safe_first, safe_second):
    """The edge reward shaped along the route (the world's :class:`RouteShaping`; rooms:
    through the doors) when the world can shape it, the edge needs a detour and
    ``train.route_reward`` is on; None otherwise (the target's own value)."""
    if not bound.task.train.route_reward:
        return None
    shaping = get(bound, RouteShaping)
    if shaping is None:
        return None
    return shaping.route_reward(target, _safe_ground(safe_first, safe_second))


def _safe_ground(safe_first, safe_second):
    if safe_second is None:
        return safe_first

    def safe(x):  # b1 then b2: a point of either part is safe ground
        return np.maximum(safe_first(x), safe_second(x))

    return safe


def can_reach(bound: Bound, etask: EdgeTask) -> bool:
    """False when the world shows that no start state can reach the edge's target through its
    safe set within the horizon (the world's :class:`Reachability`; rooms: closed doors, the
    safe set's boxes and the largest step); True otherwise, or when unknown."""
    reach = get(bound, Reachability)
    if reach is None:
        return True
    safe = _safe_ground(etask.safe_first, etask.safe_second)
    ok = reach.reachable(etask.target, safe, etask.start_states, etask.horizon)
    return bool(np.asarray(ok).any())


def stop_reason(log: list[dict[str, Any]], iterations: int) -> StopReason:
    """Which rule ended a learner's run, from its last log row: the rule and its words. The
    row's own ``iterations`` (its learner's count, TD3's in episodes) wins over
    ``iterations``."""
    if not log:
        return StopReason(StopRule.NO_ITERATIONS, "no iterations")
    last, it = log[-1], int(log[-1].get("iteration", len(log)))
    iterations = int(last.get("iterations", iterations))
    if last.get("gave_up"):
        return StopReason(
            StopRule.GAVE_UP,
            f"gave up at iteration {it} of {iterations} (no progress towards the target)",
        )
    if last.get("plateaued"):
        return StopReason(StopRule.PLATEAU, f"plateau at iteration {it} of {iterations} (training success "
                          f"{last.get('success_rate', 0.0):.3f})")  # fmt: skip
    chk = last.get("check_success")
    if chk is not None and it < iterations:
        return StopReason(
            StopRule.PASSED_CHECK, f"passed the check at iteration {it} of {iterations} ({chk:.3f})"
        )
    return StopReason(StopRule.BUDGET, f"used its budget ({it} iterations)")


def estimate(
    task: EdgeTask, policy, episodes: int, rng: np.random.Generator, batch: int | None = None
):
    """Success of ``policy`` on ``episodes`` fresh rollouts: (successes, steps, reached states)."""
    reached: list[np.ndarray] = []

    def keep(env) -> None:
        if env.success.any():
            reached.append(task.sim.get_states()[env.success])

    successes, _, steps = roll_out(task, policy, episodes, rng, batch=batch, on_batch=keep)
    states = np.concatenate(reached) if reached else np.zeros((0, task.sim.state_dim))
    return successes, steps, states


def load_edge_policy(run_dir: Path, rec: EdgeRecord, sim=None, *, algo: str):
    """The saved policy of one edge (the one place a run's policies are loaded), of the
    class learner ``algo`` declares (``LearnerEntry.policy``): checksum, recorded
    architecture (and the simulator's dimensions), finite values, obs_std > 0."""
    path = ck.run_file(run_dir, rec.weights)
    cls = learner(algo).policy_class()
    shapes_of = getattr(cls, "shapes", None)  # a policy class that can say its tensors' shapes
    shapes = shapes_of(rec.architecture) if shapes_of is not None else None
    tensors = check_tensors(path, ck.load_tensors(path, rec.weights_sha256, shapes))
    try:
        policy = cls.from_state(tensors, rec.architecture)
    except (KeyError, ValueError, TypeError, IndexError) as e:
        raise CheckpointError(
            f"{path}: weights do not fit the recorded architecture ({e}); the run directory "
            "is damaged"
        ) from None
    check_policy(path, policy)
    if sim is not None and (policy.obs_dim, policy.act_dim) != (sim.obs_dim, sim.act_dim):
        raise CheckpointError(
            f"{path}: the policy maps {policy.obs_dim} observations to {policy.act_dim} "
            f"actions, the environment has {sim.obs_dim} and {sim.act_dim}"
        )
    return policy


def load_edge_states(run_dir: Path, rec: EdgeRecord, sim) -> np.ndarray:
    """The saved reached states of one edge, checked (shape, dtype, finite, in the world)."""
    path = ck.run_file(run_dir, rec.states)
    rows = rec.reached_states or None  # runs written before the count: checked below
    cols = sim.state_dim if sim is not None else None
    return check_states(path, ck.load_array(path, rec.states_sha256, rows, cols), rec, sim)


@dataclass
class TrainedEdge:
    """What training one edge returns (from this process or a worker)."""

    policy: Any
    train_env_steps: int
    successes: int
    estimate_env_steps: int
    states: np.ndarray
    log: list[dict[str, Any]]
    wall_s: float
    stop: str = ""  # which rule stopped the learner, in words
    stop_rule: StopRule | None = None  # that rule
    retries: list[dict[str, Any]] | None = None  # earlier learner runs of a retried edge
    horizon: int = 0  # the edge's step limit (0: not known, a store record)
    reused: bool = False  # read from the edge store, not trained by this run
    reused_env_steps: int = 0  # of the steps above, those a store record spent (its own cost)


def train_edge(
    b: Bound,
    edge: Edge,
    start: np.ndarray,
    prefix: Any = None,
    batch: int | None = None,
    on_iter: Any = None,
    attempt: int = 0,
    episodes: int | None = None,
    *,
    key: EdgeKey,
    shared: int | None = None,
    other: tuple[str, Any] | None = None,
) -> TrainedEdge:
    """Learn one edge's policy from ``start`` and estimate it on fresh rollouts. Depends only
    on the task, the edge, ``start`` and ``attempt`` (random streams from ``key``, the
    edge's :func:`edge_key`; a retry, ``attempt`` k > 0, learns from a stream of its own on
    ``episodes``, at a larger noise, :func:`retry_learner`), so it gives the same result in any process and in any
    order. ``shared``: the retries that share the first try's budget and noise (default
    :func:`shared_retries`; 0 for a retry of a weak path edge, :func:`weak_path_edge`).
    ``other``: a (name, settings) learner that learns this try in place of the task's
    (:func:`weak_retry_learner`).

    An edge whose target the world shows out of reach (:func:`can_reach`) is not trained:
    one learner iteration makes the policy that the estimate rolls out."""
    task, cfg = b.task, b.task.train
    etask = edge_task(b, edge, start)
    etask.prefix = prefix  # replay mode: drive the sim to the source first
    t0 = time.perf_counter()
    budget = cfg.episodes_per_edge if episodes is None else episodes
    # the try's settings made here, once, and only then asked for their iteration unit and
    # handed to the learner (docs/benchmarks.md, "The walk of a setting")
    common = shared_retries(task) if shared is None else shared
    algo = cfg.algo if other is None else other[0]
    learner_cfg = retry_learner(task.learner, attempt, common) if other is None else other[1]
    per_iter = episodes_per_iteration(learner_cfg)
    why_not = untrainable(b, edge, etask)
    out_of_reach = bool(why_not)
    if out_of_reach:
        budget = max(1, per_iter)
    rng = edge_rng(key, 0 if attempt == 0 else 1 + attempt)
    result = learner(algo).learn_fn()(etask, learner_cfg, rng, on_iter, episodes=budget)
    iterations = max(1, budget // per_iter) if per_iter else len(result.log)
    stop = stop_reason(result.log, iterations)
    if out_of_reach:
        stop = StopReason(StopRule.NOT_TRAINED, f"not trained: {why_not}")
    succ, est_steps, states = estimate(
        etask, result.policy, cfg.estimate_episodes, edge_rng(key, 1), batch
    )
    log = result.log if attempt == 0 else [{**r, "attempt": attempt} for r in result.log]
    return TrainedEdge(
        result.policy,
        int(result.env_steps) + etask.probe_env_steps,
        int(succ),
        int(est_steps),
        states,
        log,
        time.perf_counter() - t0,
        stop=stop.text,
        stop_rule=stop.rule,
        horizon=etask.horizon,
    )


def untrainable(b: Bound, edge: Edge, etask: EdgeTask) -> str:
    """Why the world shows the edge cannot succeed from its start states ("" when it may):
    its target is empty (:class:`RegionEmptiness`), or no route reaches it through the safe
    set within the horizon (:func:`can_reach`; with the horizon that would, where one does)."""
    emptiness = get(b, RegionEmptiness)
    region = b.graph.target(edge)
    if emptiness is not None and emptiness.region_empty(region, etask.target):
        return f"no state satisfies its target {to_text(region)}"
    if can_reach(b, etask):
        return ""
    need = route_need(b, edge, etask.start_states)
    words = f"no route through the safe set reaches the target within {etask.horizon} steps"
    if need is not None and np.isfinite(need):
        n = horizon_for(need, 0)
        return f"{words}; {n} steps would reach it (train.steps_per_edge: {n})"
    return words


def reused(stored: StoredEdge, algo: str) -> TrainedEdge:
    """A store record as what training its edge returned (its policy rebuilt from its
    checked tensors, its steps at their original cost)."""
    return TrainedEdge(
        learner(algo).policy_class().from_state(stored.tensors, stored.architecture),
        stored.train_env_steps,
        stored.successes,
        stored.estimate_env_steps,
        stored.states,
        stored.log,
        stored.wall_s,
        stop=stored.stop,
        stop_rule=StopRule.of_words(stored.stop),  # a store record keeps the words only
        reused=True,
        reused_env_steps=stored.env_steps,
    )


def from_store(store: EdgeStore | None, key: EdgeKey, b: Bound, edge: Edge) -> TrainedEdge | None:
    """The edge of ``key`` from the store (checked in full, its reached states against the
    edge's target and safety), or None."""
    if store is None or not key.storable:
        return None
    got = store.get(key, b.sim)
    if got is None:
        return None
    why = reached_states_problem(b, edge, got.states)
    if why:
        store.refuse(key.key, f"{store.record_dir(key.key)}/states.npy: {why}")
        return None
    return reused(got, b.task.train.algo)


def reached_states_problem(b: Bound, edge: Edge, states: np.ndarray) -> str:
    """Why ``states`` cannot be where the edge's successful rollouts ended ("" when they
    can): each satisfies the target and the safety that held at its end. Checked where a
    world's observations are its states (:class:`ObservedStates`); elsewhere predicates read
    observations the states do not give without the simulator."""
    seen = get(b.sim, ObservedStates)
    if seen is None or not seen.states_observed or not len(states):
        return ""
    s = edge.safety
    first, second = (s.pred, None) if isinstance(s, Always) else (s.first, s.second)
    if not (np.asarray(b.pred_fn(b.graph.target(edge))(states)) > 0).all():
        return f"a reached state is not in the edge's target {to_text(b.graph.target(edge))}"
    safe = np.asarray(b.pred_fn(first)(states)) > 0
    if second is not None:
        safe |= np.asarray(b.pred_fn(second)(states)) > 0
    if not safe.all():
        return f"a reached state breaks the edge's safety ({s.text()})"
    return ""


def train_once(
    store: EdgeStore | None, key: EdgeKey, b: Bound, edge: Edge, train: Any
) -> TrainedEdge:
    """``train()`` (a :class:`TrainedEdge`) unless the store has the edge of ``key``; under
    the key's lock, so that processes needing the same edge train it once: the others
    wait, then read the record the first one wrote."""
    if store is None or not key.storable:
        return train()

    def waiting(pid: int | None) -> None:
        who = f"pid {pid}" if pid else "another process"
        store.note(f"waiting for edge u{edge.src} -> u{edge.dst} [{to_text(b.graph.target(edge))}]: "
                   f"it is being trained by {who} (its record is then reused)")  # fmt: skip

    with store.lock(key.key, waiting):
        hit = from_store(store, key, b, edge)
        if hit is not None:
            return hit
        out = train()
        tensors, arch = out.policy.to_state()
        stats = {
            "successes": out.successes,
            "episodes": b.task.train.estimate_episodes,
            "train_env_steps": out.train_env_steps,
            "estimate_env_steps": out.estimate_env_steps,
            "iterations": len(out.log),
            "wall_s": round(out.wall_s, 3),
            "stop": out.stop,
        }
        about = {
            "world": b.task.env.name,
            "task": b.task.name,
            "edge": edge.key,
            "learner": b.task.train.algo,
            "seed": b.task.seed,
        }
        store.put(key, tensors, arch, out.states, out.log, stats, about)
    return out


def _record_try(old: EdgeRecord, attempt: int) -> dict[str, Any]:
    """The :attr:`EdgeRecord.retries` entry of the try whose policy ``old`` holds, as try
    ``attempt``: its stop reason, and the iterations and env steps the other tries left."""
    return {
        "attempt": attempt,
        "stop": old.stop,
        "iterations": old.iterations - sum(r["iterations"] for r in old.retries),
        "env_steps": old.env_steps - sum(r["env_steps"] for r in old.retries),
    }


def after_retry(old: EdgeRecord, old_log: list[dict[str, Any]], out: TrainedEdge) -> TrainedEdge:
    """The retried edge as one result: ``out`` (the new learner run and its estimate) with
    the earlier runs' steps (their estimates included: they were spent), log rows and
    :attr:`EdgeRecord.retries` entry in front."""
    before = [*old.retries, _record_try(old, len(old.retries))]
    return TrainedEdge(
        out.policy,
        old.env_steps + out.train_env_steps,
        out.successes,
        out.estimate_env_steps,
        out.states,
        old_log + out.log,
        old.wall_s + out.wall_s,
        stop=out.stop,
        stop_rule=out.stop_rule,
        retries=before,
        horizon=out.horizon,
        reused=out.reused,
        reused_env_steps=old.reused_env_steps + out.reused_env_steps,
    )


def better_try(
    old: EdgeRecord,
    old_log: list[dict[str, Any]],
    out: TrainedEdge,
    policy: Any,
    states: np.ndarray,
) -> tuple[TrainedEdge, bool]:
    """A retry of a weak path edge (:func:`weak_path_edge`) as one result, and whether the new
    try is the one kept: the try whose estimate succeeded more often (on a tie the earlier),
    with its policy, states, estimate and stop reason; every try's steps (their estimates
    included: they were spent) and log rows, the new try's after the earlier runs'; the
    tries not kept in :attr:`EdgeRecord.retries`, in the order of their attempts, each with
    its estimate's successes. ``policy`` and ``states``: those of ``old``'s kept try."""
    attempt = len(old.retries) + 1
    taken = {r["attempt"] for r in old.retries}
    kept_before = next(n for n in range(attempt) if n not in taken)  # old's kept try
    before = {**_record_try(old, kept_before), "successes": old.successes}
    new = {
        "attempt": attempt,
        "stop": out.stop,
        "iterations": len(out.log),
        "env_steps": out.train_env_steps + out.estimate_env_steps,
        "successes": out.successes,
    }
    won = out.successes > old.successes
    first, other = (out, before) if won else (old, new)
    spent = old.env_steps + out.train_env_steps + out.estimate_env_steps
    estimate_steps = first.estimate_env_steps
    return TrainedEdge(
        out.policy if won else policy,
        spent - estimate_steps,
        first.successes,
        estimate_steps,
        out.states if won else states,
        old_log + out.log,
        old.wall_s + out.wall_s,
        stop=first.stop,
        stop_rule=out.stop_rule if won else StopRule.of_record(old),
        retries=sorted([*old.retries, other], key=lambda r: r["attempt"]),
        horizon=out.horizon,
        reused=out.reused,
        reused_env_steps=old.reused_env_steps + out.reused_env_steps,
    ), won


SHARED_RETRIES = 2
"""Retries 1 and 2 learn on the budget the earlier tries left, at the learner's own noise
(as before: the shipped runs that needed them stay bit for bit what they were), in a task
that sets its edges' step limit (``steps_per_edge``); with DiRL's route horizons
(``train.route_horizon``, a task that does not) every retry has a budget and a noise of its
own (:func:`shared_retries`)."""
RETRY_NOISE = 2.0
"""A retry k > :data:`SHARED_RETRIES` with the task's learner learns on a whole
``train.episodes_per_edge`` of its own, exploring with the learner's ``noise`` times
``RETRY_NOISE**(k - SHARED_RETRIES)``. A
try that froze (its policy's output saturated on a move the world rejects, in a doorway,
repeated to the end: no perturbation of the original size changes it) is seldom freed by
a fresh stream at the same noise; at twice the noise the frozen tries of ``(reach(1, 1)
ensuring avoid(1, 0))`` succeed (docs/benchmarks.md, "Retries that can succeed")."""


def shared_retries(task: Any) -> int:
    """How many retries share the first try's budget and noise: :data:`SHARED_RETRIES`, or
    none for DiRL with each edge's horizon from its route (``train.route_horizon``): there a
    first try that froze in a doorway is retried at once at twice the noise on a budget of
    its own (the frozen turns of ``(reach(1, 1) ensuring avoid(1, 0))``: docs/benchmarks.md,
    "Retries that can succeed")."""
    cfg = task.train
    return 0 if cfg.method == "dirl" and cfg.route_horizon else SHARED_RETRIES


def retry_budget(b: Bound, rec: EdgeRecord) -> int:
    """Training episodes a retry of the edge of ``rec`` may spend: 0 unless no estimate
    rollout succeeded, its learner gave up (or, on a retry, spent the budget the tries
    share) and retries are left (``train.edge_retries``); the first two retries have the
    budget the earlier tries left (at least two iterations of it, whatever the learner: its
    settings say what an iteration spends, :class:`~dirl_cli.algos.base.IterationUnit`),
    each later one a whole ``train.episodes_per_edge`` of its own."""
    cfg = b.task.train
    per_iter = episodes_per_iteration(b.task.learner)
    rule = StopRule.of_record(rec)
    spent = bool(rec.retries) and rule is StopRule.BUDGET
    if not per_iter or rec.successes or not (rule is StopRule.GAVE_UP or spent):
        return 0
    if len(rec.retries) >= cfg.edge_retries:
        return 0
    if len(rec.retries) >= shared_retries(b.task):  # a retry with a budget of its own
        return cfg.episodes_per_edge
    left = cfg.episodes_per_edge - rec.iterations * per_iter
    if left >= 2 * per_iter:
        return left
    return cfg.episodes_per_edge if cfg.edge_retries > SHARED_RETRIES else 0


WEAK_STOPS = (StopRule.BUDGET, StopRule.PLATEAU, StopRule.GAVE_UP)
"""The rules that stop a learner short of what it was asked for (its budget spent, a
plateau, giving up): an edge they stopped may learn more on a try of its own. Not a passed
check (the learner's own bar was met), and not an edge the world shows out of reach."""


def path_share(target: float, edges: int) -> float:
    """The estimate each of a path's ``edges`` edges needs for their product (the path's
    estimated success, the paper's Theorem 3.2 bound) to reach ``target``."""
    return float(target) ** (1.0 / max(1, edges))


def weak_retry_budget(b: Bound, rec: EdgeRecord, share: float) -> int:
    """Training episodes a retry of the path edge of ``rec`` may spend because its estimate
    is below ``share`` (what the path needs of it, :func:`path_share`): a budget of its
    own (:func:`weak_retry_episodes`) when its kept try succeeded at all but less often
    than that, its learner stopped short (:data:`WEAK_STOPS`), retries are left
    (``train.edge_retries``) and its latest retry was not a losing one
    (:func:`last_try_lost`); 0 otherwise."""
    cfg = b.task.train
    if not episodes_per_iteration(b.task.learner) or len(rec.retries) >= cfg.edge_retries:
        return 0
    if not rec.successes or rec.estimate >= share or StopRule.of_record(rec) not in WEAK_STOPS:
        return 0
    if last_try_lost(rec):
        return 0
    return weak_retry_episodes(b)


def last_try_lost(rec: EdgeRecord) -> bool:
    """Whether the latest try of ``rec`` is among the tries not kept (:func:`better_try`): a
    weak edge's retry that landed no better than the kept try. Its edge is not retried
    again: in the family's retried edges a fresh stream landed where the first did
    (MountainCar's 160, 0, 160, 160 of 500; Acrobot's 466, 469, 455, 467; ARS's 337, 337,
    337), so the tries after a losing one cost a budget each and kept nothing
    (docs/benchmarks.md, "A value learner for continuous worlds")."""
    return any(r.get("attempt") == len(rec.retries) for r in rec.retries)


def weak_path_edge(
    b: Bound, records: dict[str, EdgeRecord], path: list[str]
) -> tuple[str, int] | None:
    """The edge of the found path ``path`` (edge keys, in order) to retry, and its budget:
    None when the path's estimated success (the product of its edges' estimates) reaches
    ``train.path_target``; else the first of its edges that :func:`weak_retry_budget`
    allows a retry, at the path's share of the target, or None when none is allowed. The
    first only: a retry that changes an edge's policy changes the start states of every
    edge after it."""
    target = b.task.train.path_target
    estimate = float(np.prod([records[k].estimate for k in path]))
    if not path or estimate >= target:
        return None
    share = path_share(target, len(path))
    for k in path:
        episodes = weak_retry_budget(b, records[k], share)
        if episodes:
            return k, episodes
    return None


def own_budget(attempt: int, shared: int = SHARED_RETRIES) -> bool:
    """Whether try ``attempt`` learns on a budget (and noise) of its own (``shared``: the
    retries that share the first try's, :func:`shared_retries`)."""
    return attempt > shared


def retry_key(
    key: EdgeKey,
    attempt: int,
    episodes: int,
    shared: int = SHARED_RETRIES,
    other: tuple[str, Any] | None = None,
) -> EdgeKey:
    """The key of retry ``attempt`` on ``episodes``: its own record (with a budget of its
    own, its noise scale among its inputs; learning with ``other``, a (name, settings)
    learner in place of the task's, that learner among them instead), the first attempt's
    streams."""
    from dirl_cli.files.dataclass_yaml import key_plain
    from dirl_cli.store import digest

    k = key.retry(attempt, episodes)
    if other is not None:
        taught = {"name": other[0], "settings": key_plain(other[1])}
        inputs = {**k.inputs, "learner": with_arithmetic(taught)}
    elif not own_budget(attempt, shared):
        return k
    else:
        inputs = {**k.inputs, "noise_scale": RETRY_NOISE ** (attempt - shared)}
    return EdgeKey(inputs, digest(inputs), k.stream, k.storable)


TD3_RETRY = {"stop_success": 0.995, "stall_checks": 10, "giveup_window": 200}
"""TD3's settings for a weak path edge's retry on a world with continuous actions, besides
its defaults: ARS's early-stop bar, and stall and give-up rules that end a try that no
longer gains (docs/benchmarks.md, "A value learner for continuous worlds")."""
TD3_RETRY_EPISODES = 2000
"""The most training episodes such a TD3 retry spends (a gradient step per env step; the
paper's Fetch edges learn in 1000)..."""
TD3_RETRY_STEPS = 100_000
"""... and at most this many env steps of edges of full length (``train.steps_per_edge``):
a 200-step world's retry gets 500 episodes, about six minutes of gradient steps here;
the family's Reacher edges (50 steps) passed their checks after 380-1425 episodes."""


def weak_retry_learner(b: Bound) -> tuple[str, Any] | None:
    """The learner a weak path edge's retry (:func:`weak_path_edge`) uses instead of the
    task's, where the task learns with ARS: a value learner, Double DQN with its defaults
    (:class:`~dirl_cli.algos.dqn.DQNConfig`) on a world with Discrete actions, TD3 with
    :data:`TD3_RETRY` on one with continuous actions; None (the task's learner, at a larger
    noise) elsewhere. ARS ends near 0.85 on Acrobot's swing-up with its whole budget, its
    policy swinging between 0.67 and 0.94 from one iteration to the next, where DQN passes
    the 0.995 check in a sixth of the env steps (docs/benchmarks.md, "A value learner for
    Discrete worlds"); ARS ends at 0.80 on Reacher's random targets after 3.3 M env steps,
    where TD3 passes in 34 k ("A value learner for continuous worlds")."""
    name = "dqn" if has_discrete_actions(b.sim) else "td3"
    if b.task.train.algo != "ars" or learner(name).policy != learner("ars").policy:
        return None  # (the run loads every try's policy as its task's learner's class)
    settings = learner(name).config_class()()
    if name == "td3":
        settings = dataclasses.replace(settings, **TD3_RETRY)
    return name, settings


def weak_retry_episodes(b: Bound) -> int:
    """The training episodes of a weak path edge's retry: ``train.episodes_per_edge``; for a
    TD3 retry at most :data:`TD3_RETRY_EPISODES` and :data:`TD3_RETRY_STEPS` steps' worth."""
    cfg = b.task.train
    other = weak_retry_learner(b)
    if not other or other[0] != "td3":
        return cfg.episodes_per_edge
    cap = min(TD3_RETRY_EPISODES, max(1, TD3_RETRY_STEPS // max(1, cfg.steps_per_edge)))
    return min(cfg.episodes_per_edge, cap)


def retry_learner(learner_cfg: Any, attempt: int, shared: int = SHARED_RETRIES) -> Any:
    """The learner settings of try ``attempt``: with a budget of its own, its ``noise``
    scaled by ``RETRY_NOISE**(attempt - shared)`` (settings without one are kept)."""
    noise = getattr(learner_cfg, "noise", None)
    if (
        not own_budget(attempt, shared)
        or not isinstance(noise, float)
        or not dataclasses.is_dataclass(learner_cfg)
    ):
        return learner_cfg
    return dataclasses.replace(learner_cfg, noise=noise * RETRY_NOISE ** (attempt - shared))


def episodes_per_iteration(learner_cfg: Any) -> int:
    """Training episodes one iteration of the learner spends (ARS: 2 x directions; TD3: its
    lockstep episodes), as its settings declare (:class:`IterationUnit`)."""
    if not isinstance(learner_cfg, IterationUnit):
        raise TypeError(
            f"{type(learner_cfg).__name__} does not say what one iteration spends: every "
            "learner's settings implement episodes_per_iteration() (algos/base.py)"
        )
    return max(0, int(learner_cfg.episodes_per_iteration()))
