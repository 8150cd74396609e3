"""ARS V2-t for a reward given once per whole rollout (SPECTRL's and TLTL's learner).

The house's edge ARS (:mod:`dirl_cli.algos.ars`) rewards an edge episode step by step;
the baselines instead score a whole rollout of H steps: SPECTRL by the shaped reward of
its task monitor, TLTL by the robustness of the trajectory. A :class:`ProductTask`
says how: it makes a :class:`Tracker` for n rollouts that turns each observation into the
policy's input (and which of its networks acts: SPECTRL has one per monitor state),
reads the policy's extra outputs (SPECTRL's edge scores) and scores the rollouts at the
end.

All 2N perturbed rollouts of an iteration step together in one batched simulator; the
policy network of rollout p in monitor state q is the q-th head of the p-th perturbed
parameter set, gathered per step. The update is the house's (and the reference's
``ars_discrete``): top b directions by max(r+, r-), sigma_R over their 2b returns,
theta += alpha nu / (b sigma_R) sum (r+ - r-) delta. Inputs are normalised per coordinate
by the running mean and std of every training input (the house's ``RunningStat``).

Steps: every simulated step is counted: the 2N x H steps of each training iteration and
the ``eval_episodes`` x H steps of each evaluation of the current policy, because the
evaluations select the returned policy (the best by success, then mean return, as the
reference) and DiRL counts its selection rollouts too. Each evaluation is a learning-curve
point (env steps so far, success on fresh rollouts judged by the spec's Boolean monitor).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated, Any, Protocol

import numpy as np

from dirl_cli.algos.ars import ARSUpdate, RunningStat, v2t_update
from dirl_cli.algos.nets import MLPPolicy, init_mlp
from dirl_cli.core.limits import MAX_ROLLOUTS, ROLLOUTS_WHY
from dirl_cli.files.dataclass_yaml import Range, field_problems, new_defaults
from dirl_cli.spec.ast import Spec, atoms
from dirl_cli.spec.semantics import satisfied_by_prefix

MAX_ITERATIONS = (
    10**7
)  # the declared bound of `iterations`; a run under an env-step budget takes it


@dataclass
@new_defaults(top=8)
class RolloutARSConfig(ARSUpdate):
    """Hyperparameters of ARS on whole-rollout rewards: the V2-t update's (defaults: SPECTRL,
    9 rooms) and the run's length, evaluations and stop."""

    iterations: Annotated[int, Range(1, MAX_ITERATIONS)] = 1000
    """ARS iterations; each rolls out 2 x directions episodes of the task's horizon."""
    eval_every: Annotated[int, Range(1, 10**7)] = 10
    """Evaluate the current policy (a curve point) every this many iterations (and after
    the last)."""
    eval_episodes: Annotated[int, Range(1, MAX_ROLLOUTS, why=ROLLOUTS_WHY)] = 100
    """Fresh rollouts per evaluation (counted in env_steps: they select the policy)."""
    stop_success: Annotated[float, Range(0, 1, open_lo=True)] | None = None
    """Stop once an evaluation reaches this success rate; None runs every iteration."""
    min_std: Annotated[float, Range(0, 1e6)] = 1e-6
    """Input coordinates whose running std is below this are not rescaled."""


class Tracker(Protocol):
    def inputs(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(policy inputs (n, in_dim), network index (n,)) for the current observations."""
        ...

    def observe(self, obs: np.ndarray, extra: np.ndarray) -> None:
        """Read the observations with the policy's extra outputs (n, extra_dim)."""
        ...

    def returns(self) -> np.ndarray:
        """The score (n,) of each rollout, after the last observation was read."""
        ...


class ProductTask(Protocol):
    sim: Any
    spec: Spec
    fns: dict
    horizon: int
    in_dim: int
    extra_dim: int
    heads: int

    def tracker(self, n: int) -> Tracker: ...


def judge(spec: Spec, fns: dict, traj: np.ndarray) -> np.ndarray:
    """The spec's Boolean monitor on each trajectory (n, L, d): some prefix satisfies it."""
    n, L, d = traj.shape
    flat = traj.reshape(-1, d)
    vals = {a: (fns[a](flat) > 0).reshape(n, L) for a in atoms(spec)}
    return np.array(
        [satisfied_by_prefix(spec, {a: v[i] for a, v in vals.items()}, length=L) for i in range(n)],
        dtype=bool,
    )


@dataclass
class HeadMLP:
    """``heads`` MLPs on the same input; row i of a batch uses network ``head[i]``.

    Output: ``act_dim`` actions (tanh scaled to [low, high]) then the extra outputs (tanh).
    ``weights[l]`` has shape (heads, in, out), ``biases[l]`` (heads, out).
    """

    weights: list[np.ndarray]
    biases: list[np.ndarray]
    in_mean: np.ndarray
    in_std: np.ndarray
    act_low: np.ndarray
    act_high: np.ndarray

    def forward(self, x: np.ndarray, head: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(actions (n, act_dim), extra outputs (n, extra_dim))."""
        ws = [w[head] for w in self.weights]
        bs = [b[head][:, None, :] for b in self.biases]
        return _forward(ws, bs, x, self.in_mean, self.in_std, self.act_low, self.act_high)

    def network(self, head: int = 0) -> MLPPolicy:
        """Network ``head`` as the house's :class:`MLPPolicy` (obs -> action), the extra
        outputs dropped: exactly TLTL's policy (one head, no extras), for export."""
        k = len(self.act_low)
        ws = [w[head].T.copy() for w in self.weights]
        bs = [b[head].copy() for b in self.biases]
        ws[-1], bs[-1] = ws[-1][:k], bs[-1][:k]
        return MLPPolicy(ws, bs, self.in_mean, self.in_std, self.act_low, self.act_high, "relu")

    def to_arrays(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """(named arrays, JSON-able architecture), for a tensor file and a manifest."""
        arrays = {"in_mean": self.in_mean, "in_std": self.in_std}
        arrays |= {"act_low": self.act_low, "act_high": self.act_high}
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            arrays[f"layers.{i}.weight"], arrays[f"layers.{i}.bias"] = w, b
        arch = {
            "kind": "head_mlp",
            "heads": int(self.weights[0].shape[0]),
            "dims": [int(self.weights[0].shape[1])] + [int(w.shape[2]) for w in self.weights],
        }
        return arrays, arch

    @classmethod
    def from_arrays(cls, arrays: Any, arch: dict[str, Any]) -> HeadMLP:
        """Rebuild from :meth:`to_arrays` output; ``ValueError``/``KeyError`` if malformed."""
        heads, dims = int(arch["heads"]), [int(d) for d in arch["dims"]]
        ws, bs = [], []
        for i in range(len(dims) - 1):
            w = np.asarray(arrays[f"layers.{i}.weight"], dtype=np.float64)
            b = np.asarray(arrays[f"layers.{i}.bias"], dtype=np.float64)
            if w.shape != (heads, dims[i], dims[i + 1]) or b.shape != (heads, dims[i + 1]):
                raise ValueError(
                    f"layer {i} has shapes {w.shape}, {b.shape}; expected"
                    f" {(heads, dims[i], dims[i + 1])}, {(heads, dims[i + 1])}"
                )
            ws.append(w)
            bs.append(b)
        get = lambda k: np.asarray(arrays[k], dtype=np.float64)  # noqa: E731
        net = cls(ws, bs, get("in_mean"), get("in_std"), get("act_low"), get("act_high"))
        if net.in_mean.shape != (dims[0],) or net.in_std.shape != (dims[0],):
            raise ValueError("input normalisation does not match the input width")
        return net


def _forward(ws, bs, x, mean, std, low, high):
    """ws[l] (n, in, out), bs[l] (n, 1, out): one network per row."""
    h = ((x - mean) / std)[:, None, :]
    for i, (w, b) in enumerate(zip(ws, bs, strict=True)):
        h = np.matmul(h, w)
        h += b
        if i < len(ws) - 1:
            np.maximum(h, 0.0, out=h)
    y = np.tanh(h[:, 0, :])
    k = len(low)
    return low + (y[:, :k] + 1.0) * 0.5 * (high - low), y[:, k:]


class ProductPolicy:
    """The learned policy as a batched stateful policy: ``reset(obs)``, then ``act(obs)``
    on every observation (the tracker, e.g. SPECTRL's monitor, reads it on the way)."""

    def __init__(self, net: HeadMLP, task: ProductTask):
        self.net, self.task = net, task
        self._tracker: Tracker | None = None

    finished: np.ndarray = np.zeros(0, dtype=bool)
    """A :class:`~dirl_cli.methods.base.RolloutPolicy`: never done before the horizon."""
    progress: np.ndarray = np.zeros(0, dtype=np.int64)
    """The network each rollout last acted with (SPECTRL: its monitor state)."""

    def reset(self, obs: np.ndarray) -> None:
        self._tracker = self.task.tracker(len(obs))
        self.finished = np.zeros(len(obs), dtype=bool)
        self.progress = np.zeros(len(obs), dtype=np.int64)

    def act(self, obs: np.ndarray) -> np.ndarray:
        if self._tracker is None:
            raise RuntimeError("ProductPolicy.act called before reset")
        x, head = self._tracker.inputs(obs)
        action, extra = self.net.forward(x, head)
        self._tracker.observe(obs, extra)  # the monitor reads s_t with this step's edge scores
        self.progress = np.asarray(head, dtype=np.int64)
        return action

    def observe(self, obs: np.ndarray, stepped: np.ndarray) -> None:
        """Nothing: the tracker reads each state in :meth:`act` (which is called on every
        state, as the monitor must see every state before it chooses an edge)."""

    def returns(self) -> np.ndarray:
        """The task's score of each rollout so far (SPECTRL: shaped reward, TLTL: robustness)."""
        if self._tracker is None:
            raise RuntimeError("ProductPolicy.returns called before reset")
        return self._tracker.returns()


def run_policy(
    policy: ProductPolicy, n: int, horizon: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """n fresh rollouts of ``horizon`` steps: (trajectories (n, horizon + 1, obs_dim), the
    task's score of each, with the last state read)."""
    sim = policy.task.sim
    obs = sim.reset(sim.initial_states(n, rng))
    traj = np.empty((n, horizon + 1, obs.shape[1]))
    traj[:, 0] = obs
    policy.reset(obs)
    for t in range(horizon):
        obs = sim.step(policy.act(obs))
        traj[:, t + 1] = obs
    policy.act(obs)  # read the last state; its action is not taken
    return traj, policy.returns()


@dataclass
class RolloutLearnResult:
    policy: ProductPolicy
    env_steps: int
    curve: list[dict[str, Any]]  # {"iteration", "env_steps", "success", "mean_return"}
    log: list[dict[str, Any]]  # one row per iteration


def _rollout(task: ProductTask, params, mean, std, low, high, states):
    """One episode per parameter set p (params[2l] (P, heads, in, out), params[2l+1]
    (P, heads, out)); returns (scores (P,), training inputs (P (H+1), in_dim))."""
    sim, horizon = task.sim, task.horizon
    P = len(states)
    rows = np.arange(P)
    obs = sim.reset(states)
    tracker = task.tracker(P)
    seen = []
    for t in range(horizon + 1):
        x, head = tracker.inputs(obs)
        seen.append(x)
        ws = [w[rows, head] for w in params[0::2]]
        bs = [b[rows, head][:, None, :] for b in params[1::2]]
        action, extra = _forward(ws, bs, x, mean, std, low, high)
        tracker.observe(obs, extra)  # the monitor reads s_t, the last state s_H included
        if t < horizon:
            obs = sim.step(action)
    return tracker.returns(), np.concatenate(seen)


@dataclass
class LearnState:
    """Everything an interrupted :func:`learn_rollouts` needs to go on exactly as if it had
    not stopped: taken after an evaluation (the generator's state included)."""

    iteration: int
    env_steps: int
    params: list[np.ndarray]
    stat_count: int
    stat_mean: np.ndarray
    stat_m2: np.ndarray
    rng_state: dict[str, Any]
    best_key: tuple[float, float] | None
    best: HeadMLP | None
    curve: list[dict[str, Any]]


def learn_rollouts(
    task: ProductTask,
    cfg: RolloutARSConfig,
    rng: np.random.Generator,
    callback: Callable[[dict[str, Any]], bool | None] | None = None,
    judge_fns: dict | None = None,
    *,
    resume: LearnState | None = None,
    on_eval: Callable[[dict[str, Any], LearnState], None] | None = None,
    max_env_steps: int | None = None,
) -> RolloutLearnResult:
    """Train ``task``'s policy; ``callback`` gets every iteration's row (False stops).
    Evaluations judge success with ``judge_fns`` (default: the task's atom functions).
    ``on_eval(point, state)`` hears of every evaluation with the state to resume from;
    ``resume`` continues from such a state (the same generator state: the same run).
    ``max_env_steps``: no iteration's rollouts and evaluation pass it; the last iteration
    it pays for runs as many directions as fit (at least one) and evaluates, so a run ends
    less than one direction's 2 H steps short of it (an evaluation due when what it would
    leave cannot pay for another evaluation and a direction moves to that last iteration).
    Raises ``ValueError`` for settings that cannot work
    (:func:`dirl_cli.files.dataclass_yaml.field_problems`)."""
    found = field_problems(cfg)
    if found:
        raise ValueError("; ".join(why for _, why in found))
    sim = task.sim
    low = np.asarray(sim.act_low, dtype=np.float64)
    high = np.asarray(sim.act_high, dtype=np.float64)
    out_dim = len(low) + task.extra_dim
    stat = RunningStat(task.in_dim)
    params: list[np.ndarray] = []
    steps, first = 0, 1
    curve: list[dict[str, Any]] = []
    best: tuple[tuple[float, float], HeadMLP] | None = None
    if resume is None:
        nets = [
            init_mlp(task.in_dim, out_dim, cfg.hidden, low, high, rng) for _ in range(task.heads)
        ]
        for layer in range(len(cfg.hidden) + 1):
            params.append(np.stack([n.weights[layer].T for n in nets]))  # (heads, in, out)
            params.append(np.stack([n.biases[layer] for n in nets]))  # (heads, out)
    else:
        params = [np.array(p, dtype=np.float64) for p in resume.params]
        stat.count, stat.mean, stat.m2 = resume.stat_count, resume.stat_mean, resume.stat_m2
        rng.bit_generator.state = resume.rng_state
        steps, first = resume.env_steps, resume.iteration + 1
        curve = list(resume.curve)
        if resume.best is not None and resume.best_key is not None:
            best = (tuple(resume.best_key), resume.best)  # type: ignore[assignment]
    n_dir, top, nu = cfg.directions, cfg.top, cfg.noise
    log: list[dict[str, Any]] = []
    per_iter = 2 * n_dir * task.horizon
    per_eval = cfg.eval_episodes * task.horizon

    def current() -> HeadMLP:
        mean, std = stat.mean_std(cfg.min_std)
        return HeadMLP(
            [p.copy() for p in params[0::2]], [p.copy() for p in params[1::2]], mean, std, low, high
        )

    for it in range(first, cfg.iterations + 1):
        n_it = n_dir  # directions this iteration: fewer in the last one a budget pays for
        if max_env_steps is not None and steps + per_iter + per_eval > max_env_steps:
            n_it = (max_env_steps - steps - per_eval) // (2 * task.horizon)
            if n_it < 1:
                break
        mean, std = stat.mean_std(cfg.min_std)
        deltas = [rng.standard_normal((n_it, *p.shape)) for p in params]
        stacked = [
            np.concatenate([p + nu * d, p - nu * d]) for p, d in zip(params, deltas, strict=True)
        ]
        starts = sim.initial_states(n_it, rng)
        returns, seen = _rollout(
            task, stacked, mean, std, low, high, np.concatenate([starts, starts])
        )
        steps += 2 * n_it * task.horizon
        stat.push(seen)
        sigma = v2t_update(params, deltas, returns, min(top, n_it), cfg.step_size, nu)
        row: dict[str, Any] = {
            "iteration": it,
            "env_steps": steps,
            "mean_return": float(returns.mean()),
            "sigma_r": sigma,
        }
        stop = False
        # the budget left after an evaluation here; below one direction, this is the last one
        left = None if max_env_steps is None else max_env_steps - steps - per_eval
        last = it == cfg.iterations or (left is not None and left < 2 * task.horizon)
        # a scheduled evaluation that would leave less than another evaluation and a direction
        # moves to the next iteration, the last, which spends what is left on directions
        defer = left is not None and not last and left < per_eval + 2 * task.horizon
        if (it % cfg.eval_every == 0 and not defer) or last:
            net = current()
            policy = ProductPolicy(net, task)
            traj, scores = run_policy(policy, cfg.eval_episodes, task.horizon, rng)
            steps += per_eval
            ok = judge(task.spec, task.fns if judge_fns is None else judge_fns, traj)
            ret = float(scores.mean())
            success = float(ok.mean())
            row.update(env_steps=steps, eval_success=success, eval_return=ret)
            point = {
                "iteration": it,
                "env_steps": steps,
                "success": success,
                "successes": int(ok.sum()),
                "episodes": len(ok),
                "mean_return": ret,
            }
            curve.append(point)
            key = (success, ret)
            if best is None or key > best[0]:
                best = (key, net)
            stop = cfg.stop_success is not None and success >= cfg.stop_success
            if on_eval is not None:
                on_eval(
                    dict(point),
                    LearnState(
                        it,
                        steps,
                        [p.copy() for p in params],
                        stat.count,
                        stat.mean.copy(),
                        stat.m2.copy(),
                        rng.bit_generator.state,
                        best[0],
                        best[1],
                        list(curve),
                    ),
                )
        log.append(row)
        if (callback is not None and callback(dict(row)) is False) or stop:
            break
    final = best[1] if best is not None else current()
    return RolloutLearnResult(ProductPolicy(final, task), steps, curve, log)
