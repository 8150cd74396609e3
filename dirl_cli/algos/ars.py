"""Augmented Random Search, V2-t (Mania, Guy and Recht 2018), for one edge policy.

Each iteration draws ``directions`` Gaussian perturbations delta_k of every weight of an
MLP policy, rolls out theta + nu delta_k and theta - nu delta_k once each from the same
start state (so each pair is a clean finite difference), keeps the ``top`` directions
ranked by max(r+, r-) and moves along them:

    theta <- theta + alpha / (b sigma_R) * sum_k (r+_k - r-_k) nu delta_k,

with sigma_R the standard deviation of the 2b returns used. Observations are normalised
per coordinate by the running mean and standard deviation of every state visited in
training (V2); the statistics change between iterations, never inside one.

All 2 x directions rollouts of an iteration run together in one :class:`EdgeVecEnv`, and
each step is one batched forward pass of the stacked perturbed weights: layer i of all
P policies is a (P, in, out) array, and ``matmul`` of the (P, 1, in) rows with it is the
layer.

Early stop: once ``check_trigger`` of an iteration's perturbed rollouts succeed, the
updated policy is rolled out ``check_episodes`` times (in batches, abandoned as soon as
``stop_success`` is out of reach) and training stops when it passes. Every simulated
step, checks included, is counted. The original code instead spent 100 rollouts per
iteration to keep the best policy so far; that is not done (it cost steps and returned
no better policy).

Giving up (``giveup_window`` w, ``giveup_gain`` g): an edge whose target is out of reach
(behind a closed door, too far for the horizon) would spend its whole budget. Each
iteration records its closest approach c_t, the highest target value any of its rollouts
reached (:attr:`~dirl_cli.envs.edge.EdgeVecEnv.progress`: along the route where the edge's reward follows one,
so an edge still getting nearer round a corner is not given up); while no training rollout has ever succeeded, ARS
stops once the mean of c over the last w iterations is still negative and has gained less
than g times its distance from 0 on the mean over the w iterations before. The test only
watches: until it fires the run is the same, random stream included.

Plateau (``plateau_window`` W, ``plateau_noise`` z, ``plateau_gain`` g, ``plateau_floor``):
an edge that does succeed but never passes the early-stop check (its policy levels off
below ``stop_success``) would also spend its whole budget. With s_t the fraction of
iteration t's perturbed rollouts that succeeded, m1 and m2 the means of s over the window
of W iterations before last and the last one, and se = sqrt((var1 + var2) / W) the
standard error of m2 - m1 from the windows' sample variances, ARS stops once
m2 >= ``plateau_floor`` and even the optimistic gain m2 - m1 + z se is below g (1 - m2),
g of the failure rate still left: another W iterations would, at best, remove less than g
of the failures. It also waits while the mean return of the last window beats the one before by more
than z of its standard errors: progress on the (route-shaped) reward that the success
rate does not show yet. The floor keeps the rule off edges whose perturbed rollouts rarely
succeed although the policy itself does (the obstacle edge: its perturbations clip the
obstacle) and off the ramp before learning takes off. Like giving up, the test only
watches, and the edge's cost is still estimated on fresh rollouts of the returned (last)
policy.

Measured: docs/benchmarks.md, "Giving up on hopeless edges", "Stopping plateaued edges".
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np

from dirl_cli.algos.base import DEFAULT_EPISODES, LearnCallback, LearnResult
from dirl_cli.algos.nets import MLPPolicy, heading, init_mlp
from dirl_cli.core.limits import (
    MAX_DIRECTIONS,
    MAX_EPISODES,
    MAX_LAYERS,
    MAX_ROLLOUTS,
    MAX_WIDTH,
    ROLLOUTS_WHY,
    WIDTH_WHY,
)
from dirl_cli.envs.abilities import get
from dirl_cli.envs.base import ArrayRows
from dirl_cli.envs.edge import EdgeTask, EdgeVecEnv, roll_out
from dirl_cli.files.dataclass_yaml import Len, NotAbove, Range, WeightsFit


@dataclass
class ARSUpdate:
    """The settings of the V2-t update and its policy network, shared by every ARS here
    (edges: :class:`ARSConfig`; whole rollouts: ``algos.rollout_ars.RolloutARSConfig``)."""

    directions: Annotated[int, Range(1, MAX_DIRECTIONS)] = 30
    """Perturbation directions N per iteration; each is rolled out as +delta and -delta."""
    top: Annotated[int, Range(1, MAX_DIRECTIONS), NotAbove("directions")] = 15
    """Directions b used in the update, the best by max(r+, r-)."""
    noise: Annotated[float, Range(0, 100, open_lo=True)] = 0.05
    """Perturbation scale nu."""
    step_size: Annotated[float, Range(0, 100, open_lo=True)] = 0.3
    """alpha. The update moves along the perturbations nu delta, not the unit directions
    delta, so the textbook step is alpha * nu = 0.015 / (b sigma_R): what the original code
    effectively used. Rooms tasks use 1.0 (measured: docs/benchmarks.md, "ARS step size")."""
    hidden: Annotated[
        tuple[Annotated[int, Range(1, MAX_WIDTH, why=WIDTH_WHY)], ...],
        Len(1, MAX_LAYERS),
        WeightsFit(
            2, 8, "for the perturbed weights (2 x directions float64 copies)", ("directions",)
        ),
    ] = (30, 30)
    """Hidden layer sizes of the MLP policy (ReLU hidden, tanh output)."""


@dataclass
class ARSConfig(ARSUpdate):
    """Hyperparameters of ARS V2-t on one edge (defaults: the DiRL paper's rooms experiments).

    The training budget is not a setting here: it is ``train.episodes_per_edge``, passed to
    :func:`learn` as ``episodes`` (iterations = episodes // (2 directions))."""

    stop_success: Annotated[float, Range(0, 1, open_lo=True)] | None = 0.995
    """Stop early once a check of the unperturbed policy succeeds this often (0.995 of 500
    rollouts: plain rooms edges plateau near 99.5%, so 1.0 would rarely stop); None never
    checks and always runs every iteration."""
    check_trigger: Annotated[float, Range(0, 1)] = 0.2
    """Check when this fraction of an iteration's perturbed rollouts succeeded."""
    check_every: Annotated[int, Range(1, MAX_EPISODES)] = 5
    """At most one check per this many iterations."""
    check_episodes: Annotated[int, Range(1, MAX_ROLLOUTS, why=ROLLOUTS_WHY)] = 500
    """Rollouts of the unperturbed policy in an early-stop check (counted in env_steps)."""
    check_passes: Annotated[int, Range(1, 1000)] = 1
    """Consecutive passing checks needed to stop."""
    min_std: Annotated[float, Range(0, 1e6)] = 1e-6
    """Observation coordinates whose running std is below this are not rescaled."""
    giveup_window: Annotated[int, Range(1, MAX_EPISODES)] | None = 40
    """Give up on an edge that no training rollout has succeeded on yet once its closest
    approach to the target has stalled: the mean, over the last ``giveup_window``
    iterations, of each iteration's best target value gained less than ``giveup_gain`` of
    the remaining gap on the mean over the window before. None never gives up."""
    giveup_gain: Annotated[float, Range(0, 1e6)] = 0.005
    """Least gain, as a fraction of the remaining gap (minus the recent window's mean), that
    counts as progress for ``giveup_window``."""
    plateau_window: Annotated[int, Range(2, MAX_EPISODES)] | None = 80
    """Stop an edge whose training success rate has levelled off: compare the mean success
    rate of the perturbed rollouts over the last ``plateau_window`` iterations with the
    window before (see ``plateau_gain``). None never stops on a plateau."""
    plateau_noise: Annotated[float, Range(0, 100)] = 3.0
    """z: the gain between the two windows counts as at most gain + z standard errors."""
    plateau_gain: Annotated[float, Range(0, 1)] = 0.2
    """Stop once that optimistic gain is below this fraction of the recent failure rate
    (1 - the recent window's mean)."""
    plateau_floor: Annotated[float, Range(0, 1)] = 0.5
    """The plateau test applies only while the recent window's mean success rate is at
    least this."""

    def iterations(self, episodes: int = DEFAULT_EPISODES) -> int:
        """ARS iterations that spend ``episodes`` training rollouts."""
        return max(1, episodes // (2 * self.directions))

    def episodes_per_iteration(self) -> int:
        """Training rollouts of one iteration: 2 x directions (the learner seam's
        :class:`~dirl_cli.algos.base.IterationUnit`)."""
        return 2 * int(self.directions)


class RunningStat:
    """Per-coordinate mean and variance of a stream of batches (Chan et al.'s merge)."""

    def __init__(self, dim: int):
        self.count = 0
        self.mean = np.zeros(dim)
        self.m2 = np.zeros(dim)

    def push(self, x: np.ndarray) -> None:
        n = len(x)
        if n == 0:
            return
        mean = x.mean(axis=0)
        m2 = ((x - mean) ** 2).sum(axis=0)
        total = self.count + n
        delta = mean - self.mean
        self.mean = self.mean + delta * (n / total)
        self.m2 = self.m2 + m2 + delta**2 * (self.count * n / total)
        self.count = total

    def mean_std(self, min_std: float) -> tuple[np.ndarray, np.ndarray]:
        if self.count < 2:
            return np.zeros_like(self.mean), np.ones_like(self.mean)
        std = np.sqrt(self.m2 / self.count)
        return self.mean.copy(), np.where(std < min_std, 1.0, std)

    def to_array(self) -> np.ndarray:
        """[count, mean..., m2...]: the whole statistic, for :attr:`LearnResult.state`."""
        return np.concatenate([[float(self.count)], self.mean, self.m2])

    @classmethod
    def from_array(cls, a: np.ndarray, dim: int) -> RunningStat:
        a = np.asarray(a, dtype=np.float64)
        if a.shape != (1 + 2 * dim,) or not np.isfinite(a).all() or a[0] < 0:
            raise ValueError(f"an observation statistic of {dim} coordinates has shape "
                             f"({1 + 2 * dim},), finite, with a count >= 0")  # fmt: skip
        stat = cls(dim)
        stat.count, stat.mean, stat.m2 = int(a[0]), a[1 : 1 + dim].copy(), a[1 + dim :].copy()
        return stat


def _rollout_stacked(
    env: EdgeVecEnv,
    weights: list[np.ndarray],
    biases: list[np.ndarray],
    mean: np.ndarray,
    std: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    states: np.ndarray,
    rng: np.random.Generator,
    head: str = "box",
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One episode per perturbed policy p, all stepped together.

    ``weights[i]`` holds the transposed layer-i weights of every policy, shape (P, in, out),
    and ``biases[i]`` shape (P, 1, out), so a layer is one batched row-vector product.
    Returns (returns (P,), success (P,), the visited observations (k, obs_dim)).
    """
    n, horizon = env.n, env.task.horizon
    obs = env.reset(rng, states)
    visited = np.empty((horizon + 1, n, obs.shape[1]))
    stepped = np.zeros((horizon + 1, n), dtype=bool)
    visited[0] = obs
    stepped[0] = True
    returns = np.zeros(n)
    inv_std = 1.0 / std
    half = 0.5 * (high - low)
    mid = low + half
    last = len(weights) - 1
    # ReLU against an array of zeros: the same numbers as against 0.0, about 3x faster at
    # these sizes (docs/benchmarks.md, "Rooms: CPU per env step")
    zeros = [np.zeros((n, 1, w.shape[-1])) for w in weights[:-1]]
    done = env.done
    for t in range(horizon):
        if np.count_nonzero(done) == n:  # every episode is over
            break
        active = ~done
        x = ((obs - mean) * inv_std)[:, None, :]
        for i, (w, b) in enumerate(zip(weights, biases, strict=True)):
            x = np.matmul(x, w)
            x += b
            if i < last:
                np.maximum(x, zeros[i], out=x)
        u = np.tanh(x[:, 0, :])
        action = heading(u) if head == "heading" else mid + u * half
        obs, reward, done, _ = env.step(action)
        returns += reward
        visited[t + 1] = obs
        stepped[t + 1] = active
    return returns, env.success.copy(), visited[stepped]


def _stack(p: np.ndarray, d: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """p + d and p - d for each perturbation d (D, *p.shape), shape (2D, *p.shape), written
    into ``out`` when given; biases come out as (2D, 1, out), ready to add to row vectors."""
    if out is None:
        out = np.empty((2 * len(d), *p.shape))
    np.add(p, d, out=out[: len(d)])
    np.subtract(p, d, out=out[len(d) :])
    return out if p.ndim == 2 else out[:, None, :]


def _draw_deltas(
    rng: np.random.Generator, n_dir: int, params: list[np.ndarray], cuts: np.ndarray
) -> tuple[np.ndarray, list[np.ndarray]]:
    """The directions of one iteration: ``rng.standard_normal((n_dir, *p.shape))`` for each
    parameter in turn, drawn in one call (the same numbers: a draw fills its array in order,
    so consecutive draws are one draw cut in pieces). ``cuts``: where each parameter's
    directions end in the flat draw. Returns (the flat draw, each parameter's directions)."""
    flat = rng.standard_normal(int(sum(n_dir * p.size for p in params)))
    parts = np.split(flat, cuts)
    return flat, [c.reshape(n_dir, *p.shape) for c, p in zip(parts, params, strict=True)]


def _policy(params: list[np.ndarray], mean, std, low, high, head: str = "box") -> MLPPolicy:
    """The MLPPolicy of ``params`` = [W0^T, b0, W1^T, b1, ...] (weights stored (in, out))."""
    return MLPPolicy(
        weights=[p.T.copy() for p in params[0::2]],
        biases=[p.copy() for p in params[1::2]],
        obs_mean=mean,
        obs_std=std,
        act_low=np.asarray(low, dtype=np.float64),
        act_high=np.asarray(high, dtype=np.float64),
        activation="relu",
        head=head,
    )


def policy_head(sim) -> str:
    """The policy head a simulator asks for (its ``policy_head``; ``box`` when it names none,
    see :data:`dirl_cli.algos.nets.HEADS`)."""
    from dirl_cli.envs.abilities import PolicyHead, get

    head = get(sim, PolicyHead)
    return "box" if head is None else str(head.policy_head)


def evaluate_success(
    policy: MLPPolicy, task: EdgeTask, episodes: int, rng: np.random.Generator
) -> tuple[float, int]:
    """Success rate of ``policy`` over ``episodes`` fresh rollouts, and the env steps spent."""
    wins, _, steps = roll_out(task, policy, episodes, rng)
    return wins / episodes, steps


def check_rollouts(
    task: EdgeTask,
    policy: MLPPolicy,
    episodes: int,
    rng: np.random.Generator,
    env: EdgeVecEnv,
    need: int,
) -> tuple[int, int]:
    """The (successes, rollouts) of ``roll_out(task, policy, episodes, rng, env=env,
    need=need)`` (an early-stop check), with its env steps added to ``env.steps_taken`` and
    the same draws taken from ``rng``, but the batches after the first stepped together.

    roll_out runs batches of ``env.n`` episodes one after another until ``episodes`` are
    tried or ``need`` successes are out of reach; each batch's starts are one
    ``rng.integers`` draw (:meth:`EdgeVecEnv.reset`) and nothing else draws. Here every
    batch's draw is made in turn, keeping the generator's state after each; the batches run
    as one stacked batch, the policy evaluated block by block (``act`` of a (batches, n,
    obs) array: one matrix product of each block per layer, as for a batch alone), and the
    episodes of a batch are independent rows of the simulator and predicates, so each
    batch ends as it would have alone. Then the batches are counted in order, stopping
    where roll_out would have, and the generator is put back to its state after the last
    batch counted. The first batch runs alone, since most failing checks stop after it.
    Tasks that start from a replayed prefix (it draws from ``rng``), and simulators whose
    rows are not plain arrays (an env instance or a physics state per row: stacking would
    multiply them; :class:`~dirl_cli.envs.base.ArrayRows`), use roll_out itself, with the same
    results (measured: docs/benchmarks.md, "Rooms: CPU per env step, second pass")."""
    if task.prefix is not None or not getattr(get(task.sim, ArrayRows), "array_rows", False):
        wins, tried, _ = roll_out(task, policy, episodes, rng, env=env, need=need)
        return wins, tried
    n, pool = env.n, task.start_states
    batches = -(-episodes // n)  # roll_out's: every batch is n, the last may overshoot
    wins = tried = ran = 0
    while ran < batches:
        k = 1 if ran == 0 else batches - ran
        draws, after = [], []
        for _ in range(k):
            draws.append(rng.integers(0, len(pool), size=n))  # as EdgeVecEnv.reset draws
            after.append(rng.bit_generator.state)
        big = EdgeVecEnv(task, k * n)
        obs = big.reset(rng, pool[np.concatenate(draws)])
        stepped = np.zeros(k * n, dtype=np.int64)  # each episode's simulated steps
        while np.count_nonzero(big.done) < k * n:
            stepped += ~big.done
            obs = big.step(policy.act(obs.reshape(k, n, -1)).reshape(k * n, -1))[0]
        for b in range(k):
            rows = slice(b * n, (b + 1) * n)
            wins += int(np.count_nonzero(big.success[rows]))
            tried += n
            env.steps_taken += int(stepped[rows].sum())
            ran += 1
            if tried - wins > episodes - need:  # roll_out stops here
                rng.bit_generator.state = after[b]
                return wins, tried
    return wins, tried


def hopeless(closest: list[float], succeeded: bool, cfg: Any) -> bool:
    """The give-up rule of every edge learner here (settings with ``giveup_window`` and
    ``giveup_gain``): no training rollout has succeeded and the closest approach stalled: the mean of
    ``closest`` (one value per iteration) over the last ``giveup_window`` iterations gained
    less than ``giveup_gain`` of the gap still left on the mean over the window before."""
    w = cfg.giveup_window
    if succeeded or w is None or len(closest) < 2 * w:
        return False
    before = sum(closest[-2 * w : -w]) / w
    recent = sum(closest[-w:]) / w
    return recent < 0.0 and recent - before < cfg.giveup_gain * -recent


def _plateaued(rates: list[float], cfg: ARSConfig, returns: list[float] | None = None) -> bool:
    """The training success rate (one value per iteration) has levelled off: over the last
    ``plateau_window`` iterations its mean m2 is at least ``plateau_floor`` and gained on
    the window before, even counted ``plateau_noise`` standard errors high, less than
    ``plateau_gain`` of 1 - m2; and the mean return (``returns``, one per iteration, when
    given) is not still rising by more than ``plateau_noise`` standard errors."""
    w = cfg.plateau_window
    if w is None or len(rates) < 2 * w:
        return False
    before, recent = np.asarray(rates[-2 * w : -w]), np.asarray(rates[-w:])
    m1, m2 = float(before.mean()), float(recent.mean())
    if m2 < cfg.plateau_floor:
        return False
    se = float(np.sqrt((before.var(ddof=1) + recent.var(ddof=1)) / w))
    if m2 - m1 + cfg.plateau_noise * se >= cfg.plateau_gain * (1.0 - m2):
        return False
    if returns is None or len(returns) < 2 * w:
        return True
    r1, r2 = np.asarray(returns[-2 * w : -w]), np.asarray(returns[-w:])
    se_r = float(np.sqrt((r1.var(ddof=1) + r2.var(ddof=1)) / w))
    return float(r2.mean() - r1.mean()) <= cfg.plateau_noise * se_r  # progress has stalled too


def v2t_update(
    params: list[np.ndarray],
    deltas: list[np.ndarray],
    returns: np.ndarray,
    top: int,
    step_size: float,
    nu: float,
) -> float:
    """One ARS V2-t step, in place: of the N directions (``returns`` holds the N returns of
    +delta, then the N of -delta), the ``top`` best by max(r+, r-) move ``params`` along
    nu * delta by ``step_size / (top * sigma_R)``, sigma_R the std of their 2 * top returns.
    Returns sigma_R (0: no step). ``deltas[i]`` has the directions on its first axis."""
    n_dir = len(returns) // 2
    r_plus, r_minus = returns[:n_dir], returns[n_dir:]
    order = np.argsort(-np.maximum(r_plus, r_minus), kind="stable")[:top]
    sigma = float(np.concatenate([r_plus[order], r_minus[order]]).std())
    if sigma > 0.0:
        coef = (r_plus[order] - r_minus[order]) * (step_size * nu / (top * sigma))
        row = coef.reshape(1, len(order))
        for p, d in zip(params, deltas, strict=True):
            # np.tensordot(coef, d[order], axes=1) without its Python overhead: the same dot
            p += np.dot(row, d[order].reshape(len(order), -1)).reshape(p.shape)
    return sigma


def learn(
    task: EdgeTask,
    cfg: ARSConfig,
    rng: np.random.Generator,
    callback: LearnCallback | None = None,
    episodes: int = DEFAULT_EPISODES,
    init: LearnResult | None = None,
) -> LearnResult:
    """Train an edge policy with ARS V2-t on a budget of ``episodes`` training rollouts.

    ``init``: the result of an earlier ``learn`` on a task with the same observation and
    action spaces and ``cfg.hidden``; training continues from its policy's weights and its
    running observation statistics (``init.state["obs_stat"]``) instead of a fresh policy
    (R-avi's warm start). The budget, early stop and giving up start afresh. Without it
    nothing changes (the fresh initialisation draws from ``rng`` as before).

    ``callback`` gets each iteration's log row (iteration, iterations, env_steps,
    mean_return, success_rate of the perturbed rollouts, sigma_r, and check_success /
    check_episodes when the policy was checked) and may return False to stop; the policy
    of the last iteration is returned either way.
    """
    sim = task.sim
    low = np.asarray(sim.act_low, dtype=np.float64)
    high = np.asarray(sim.act_high, dtype=np.float64)
    if init is None:
        start = init_mlp(sim.obs_dim, sim.act_dim, cfg.hidden, low, high, rng)
        stat = RunningStat(sim.obs_dim)
    else:
        start, stat = _warm_start(init, sim.obs_dim, sim.act_dim, cfg, policy_head(sim))
    head = policy_head(sim)
    # theta, in the forward pass's layout: [W0^T, b0, W1^T, b1, ...], weights as (in, out)
    params = [
        p for w, b in zip(start.weights, start.biases, strict=True) for p in (w.T.copy(), b.copy())
    ]
    n_dir, top, nu = cfg.directions, min(cfg.top, cfg.directions), cfg.noise
    iterations = cfg.iterations(episodes)
    env = EdgeVecEnv(task, 2 * n_dir)  # the training rollouts
    check_env = EdgeVecEnv(task, 2 * n_dir)  # checks of the unperturbed policy
    need = int(np.ceil((cfg.stop_success or 0.0) * cfg.check_episodes - 1e-9))
    last_check = -cfg.check_every
    passed = 0  # consecutive passing checks
    closest: list[float] = []  # per iteration: the best target value any rollout reached
    rates: list[float] = []  # per iteration: the fraction of its rollouts that succeeded
    mean_returns: list[float] = []  # per iteration: the mean return of its rollouts
    succeeded = False  # some training rollout has succeeded
    log: list[dict] = []
    cuts = np.cumsum([n_dir * p.size for p in params])[:-1]
    buffers = [np.empty((2 * n_dir, *p.shape)) for p in params]  # the perturbed weights
    for it in range(1, iterations + 1):
        mean, std = stat.mean_std(cfg.min_std)
        flat, deltas = _draw_deltas(rng, n_dir, params, cuts)
        scaled = np.split(nu * flat, cuts)  # nu delta, every parameter's in one call
        stacked = [
            _stack(p, d.reshape(n_dir, *p.shape), out)
            for p, d, out in zip(params, scaled, buffers, strict=True)
        ]
        idx = rng.integers(0, len(task.start_states), size=n_dir)
        states = task.start_states[np.concatenate([idx, idx])]  # each +- pair shares a start
        returns, success, visited = _rollout_stacked(
            env, stacked[0::2], stacked[1::2], mean, std, low, high, states, rng, head
        )
        stat.push(visited)
        closest.append(float(env.progress.max()))
        succeeded = succeeded or bool(success.any())

        sigma = v2t_update(params, deltas, returns, top, cfg.step_size, nu)

        row = {
            "iteration": it,
            "iterations": iterations,
            "env_steps": 0,
            "mean_return": float(returns.mean()),
            "success_rate": float(success.mean()),
            "sigma_r": sigma,
            "closest": closest[-1],
        }
        rates.append(row["success_rate"])
        mean_returns.append(row["mean_return"])
        stop = hopeless(closest, succeeded, cfg)
        if stop:
            row["gave_up"] = True
        elif _plateaued(rates, cfg, mean_returns):
            row["plateaued"] = stop = True
        if (
            cfg.stop_success is not None
            and row["success_rate"] >= cfg.check_trigger
            and it - last_check >= cfg.check_every
        ):
            last_check = it
            policy = _policy(params, *stat.mean_std(cfg.min_std), low, high, head)
            wins, tried = check_rollouts(task, policy, cfg.check_episodes, rng, check_env, need)
            rate = wins / tried
            row["check_success"] = rate
            row["check_episodes"] = tried
            passed = passed + 1 if tried >= cfg.check_episodes and rate >= cfg.stop_success else 0
            stop = stop or passed >= cfg.check_passes
        row["env_steps"] = env.steps_taken + check_env.steps_taken
        log.append(row)
        if (callback is not None and callback(dict(row)) is False) or stop:
            break
    policy = _policy(params, *stat.mean_std(cfg.min_std), low, high, head)
    steps = env.steps_taken + check_env.steps_taken
    return LearnResult(policy=policy, env_steps=steps, log=log, state={"obs_stat": stat.to_array()})


def _warm_start(
    init: LearnResult, obs_dim: int, act_dim: int, cfg: ARSConfig, head: str = "box"
) -> tuple[MLPPolicy, RunningStat]:
    """``init``'s policy and running statistics, checked against this task and ``cfg``."""
    pol = init.policy
    if not isinstance(pol, MLPPolicy) or pol.activation != "relu":
        raise ValueError("ARS continues only from an ARS policy (a ReLU MLPPolicy)")
    if pol.head != head:
        raise ValueError(f"the initial policy's head is {pol.head!r}, this task's is {head!r}")
    if (pol.obs_dim, tuple(pol.hidden), pol.act_dim) != (obs_dim, tuple(cfg.hidden), act_dim):
        raise ValueError(
            f"the initial policy is {pol.obs_dim} -> {pol.hidden} -> {pol.act_dim}, this "
            f"task's is {obs_dim} -> {list(cfg.hidden)} -> {act_dim}"
        )
    state = init.state or {}
    if "obs_stat" not in state:
        raise ValueError("the initial result carries no observation statistics (obs_stat)")
    return pol, RunningStat.from_array(state["obs_stat"], obs_dim)
