"""R-avi (Jothimurugan, Bastani and Alur, AISTATS 2021): abstract value iteration over the
abstract graph's subgoal regions, alternating with option training
(docs/reward-machine-methods.md).

The abstract states are the graph's vertices, each with its region (the initial vertex:
the start distribution), the options its edges. Each outer iteration

1. trains every edge's option with ARS (:func:`dirl_cli.algos.ars.learn`, on the edge's
   :class:`~dirl_cli.envs.edge.EdgeTask` as DiRL poses it, continuing from the option's
   policy of the round before: ``warm_start``) from the start distribution D_q
   of its source region: the states the greedy path reached there so far, or, while there
   are none, states drawn uniformly from the region (hence a region sampler is needed);
2. estimates the abstract SMDP from ``smdp_rollouts`` rollouts per option:
   P(q, e) = mean of gamma^len over the rollouts that reach the target, R(q, e) =
   ``bonus`` P(q, e) when the target is final (reaching no target is failure, value 0);
3. runs value iteration, V(q) = max_e R(q, e) + P(q, e) V(dst(e)), V(final) = 0, and walks
   the greedy path from the initial vertex, running each option ``sample_rollouts`` times
   from D_src and adding the states that reached the target to D_dst;
4. evaluates the greedy path's policy (a path policy, as DiRL's) on ``eval_episodes``
   fresh rollouts, and logs a curve point.

**Success is the spec's**, judged by its monitor on the whole rollout, like every method
(``curve.jsonl``'s ``success``). The paper plots R-avi's *reach probability of the final
region* instead, an upper bound: the abstraction does not see the edges' safety
constraints (obstacles), so a rollout may reach the final region unsafely. Each curve row
also has that number, ``reach_final`` (the path policy completed its path).

**What R-avi needs.** Disjoint regions (its abstract state is *the* region a state is in)
and sampling from a region (at iteration 0 only the start region has reached states).
Both are checked before anything is trained: rooms worlds can sample any region (rejection
sampling over the world's box); other environments cannot, and a task whose regions
overlap (9-rooms phi1 starts and ends in room (0, 0)) is refused, with the reason.

**Two variants** (``variant``). ``reference`` (``--method ravi``, the one the paper compares
against): the AVI code's ARS settings (N 30, b 15, nu 0.05, alpha 0.3, 200 iterations per
option per round) whatever the task file's ``train.ars`` says, and none of DiRL's
stopping rules (no early-stop checks, no giving up, no plateau stop), so every option
retrains its full budget every round, the retraining cost the paper names as R-avi's
reason not to scale. ``strengthened`` (``--method ravi-plus``): the task file's ARS
(``train.ars``: on the shipped rooms tasks step 1.0 and DiRL's early stop, give-up and
plateau rules), so an option that is solved stops early, and DiRL's retries
(``train.edge_retries``): when a round's value iteration finds no path of positive value,
each option whose ARS gave up before any estimate rollout succeeded is trained again from
scratch, on a fresh stream and the round's episodes left, and value iteration runs again
(:meth:`_Trainer.retry_given_up`); stronger and cheaper than the paper's R-avi.

**Differences from the reference** (its DiRL adapter is not public): options are DiRL's
edge tasks (shaped reach + safety reward, success = target reached safely, the task's
``steps_per_edge``) rather than the AVI code's distance-to-centre return with a bonus,
ending on any other region. As in the reference, every option's ARS continues from its policy
of the round before (weights and running observation statistics, ``warm_start``; the
budget, early stop and giving up start afresh each round). Counted env steps: ARS (with
its checks), SMDP estimation and sampling rollouts; the curve's evaluation rollouts are
not. ``env_steps`` caps the counted steps: no ARS iteration starts that could pass it
(with one estimate rollout's H steps to spare), the option's estimate then takes as many
of its ``smdp_rollouts`` as the budget still pays for, and the round ends there: options
it did not reach keep their last round's estimate (an option never trained is not
chosen), value iteration picks the path, and no start states are sampled for a round that
will not run. With ARS's early-stop checks (``ravi-plus``), an iteration that could pass
the budget only by its check is run, with the option's remaining ones, without checks. So a
run never counts more than ``env_steps`` and ends at most one ARS iteration (2 N H steps)
and one estimate rollout short of it (``stopped`` in the record says which limit ended it).
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dirl_cli.algos.ars import ARSConfig, RunningStat
from dirl_cli.algos.ars import learn as ars_learn
from dirl_cli.algos.base import LearnResult
from dirl_cli.algos.nets import MLPPolicy
from dirl_cli.core.errors import CheckpointError, TrainingError
from dirl_cli.core.stats import wilson_interval
from dirl_cli.envs.edge import EdgeTask, EdgeVecEnv
from dirl_cli.graph import Edge
from dirl_cli.methods.base import MethodBase, TrainContext
from dirl_cli.methods.dirl import INITIAL_POOL, PathRollout, edge_task, load_edge_policy
from dirl_cli.methods.edges import stop_reason
from dirl_cli.run import checkpoint as ck
from dirl_cli.run import layout
from dirl_cli.run.callbacks import EdgeFiles, RunFiles
from dirl_cli.run.record import EdgeRecord, RunManifest
from dirl_cli.run.tensorcheck import check_pool, check_tensors
from dirl_cli.spec.printer import to_text
from dirl_cli.task.method_config import RAVIConfig

if TYPE_CHECKING:  # annotations only: a method module never imports the binding layer
    from dirl_cli.task.bind import Bound

POOL_CAP = 5000  # states kept per region's start distribution
REFERENCE_ARS = ARSConfig(
    directions=30, top=15, noise=0.05, step_size=0.3, hidden=(30, 30),
    stop_success=None, giveup_window=None, plateau_window=None,
)  # fmt: skip
"""The AVI reference code's ARS (N 30, b 15, nu 0.05, alpha 0.3), with none of DiRL's
stopping rules."""


class SampledRegions:
    """Region membership and uniform sampling in a world that can sample its states (its
    :class:`~dirl_cli.envs.abilities.RegionSampling`: the start distribution for the initial
    vertex, rejection sampling over the world's box for the others)."""

    def __init__(self, bound: Bound):
        from dirl_cli.envs.abilities import RegionSampling, get

        world = get(bound, RegionSampling)
        if world is None:
            raise TrainingError(
                f"{bound.task.path}: R-avi needs to sample states from every subgoal region, "
                f"which env kind `{bound.task.env.kind}` cannot do (only worlds that declare "
                "RegionSampling can, as rooms worlds do); use another --method (dirl, qrm, "
                "crm, hrm, spectrl, tltl)"
            )
        self.bound, self.sim, self.world = bound, bound.sim, world
        self.initial = bound.graph.initial

    def contains(self, v: int, s: np.ndarray) -> np.ndarray:
        if v == self.initial:
            return self.world.in_start(s)
        return self.bound.pred_fn(self.bound.graph.region(v))(s) > 0

    def sample(self, v: int, n: int, rng: np.random.Generator) -> np.ndarray:
        if v == self.initial:
            return self.sim.initial_states(n, rng)
        got: list[np.ndarray] = []
        have = 0
        for _ in range(200):
            s = self.world.uniform_states(20_000, rng)
            s = s[self.contains(v, s)]
            got.append(s)
            have += len(s)
            if have >= n:
                return np.concatenate(got)[:n]
        raise TrainingError(
            f"{self.bound.task.path}: R-avi found no states in the region of u{v} "
            f"({to_text(self.bound.graph.region(v))}) by sampling the world (4 M uniform "
            "draws); an empty or tiny region cannot be an abstract state: use --method dirl"
        )

    def check_disjoint(self, rng: np.random.Generator) -> None:
        g = self.bound.graph
        samples = {v.id: self.sample(v.id, 500, rng) for v in g.vertices}
        for a in g.vertices:
            for b in g.vertices:
                if a.id != b.id and self.contains(b.id, samples[a.id]).any():
                    raise TrainingError(
                        f"{self.bound.task.path}: R-avi needs disjoint subgoal regions (its "
                        f"abstract state is the one region a state is in), but u{a.id} "
                        f"({self._name(a.id)}) and u{b.id} ({self._name(b.id)}) overlap; "
                        "use another --method, or a spec whose subgoal regions are disjoint"
                    )

    def _name(self, v: int) -> str:
        if v == self.initial:
            return "the start distribution"
        return to_text(self.bound.graph.region(v))


def _rollouts(task: EdgeTask, policy, n: int, rng, gamma: float):
    """n rollouts of an option: (discounted success gamma^len or 0, reached states, steps)."""
    env = EdgeVecEnv(task, n)
    obs = env.reset(rng)
    length = np.zeros(n, dtype=np.int64)
    while not env.done.all():
        active = ~env.done
        obs, _, _, _ = env.step(policy.act(obs))
        length[active] += 1
    disc = np.where(env.success, gamma**length, 0.0)
    return disc, task.sim.get_states()[env.success], env.steps_taken


def value_iteration(graph, p: dict[str, float], r: dict[str, float], sweeps: int):
    """V over the vertices and the greedy edge of each non-final vertex (None: no edge)."""
    v = dict.fromkeys((u.id for u in graph.vertices), 0.0)
    best: dict[int, Edge | None] = {}
    for _ in range(sweeps):
        changed = False
        for u in graph.vertices:
            if u.id in graph.finals:
                continue
            out = graph.outgoing(u.id)
            vals = [r[e.key] + p[e.key] * v[e.dst] for e in out]
            new = max(vals) if vals else 0.0
            best[u.id] = out[int(np.argmax(vals))] if vals else None
            changed |= new != v[u.id]
            v[u.id] = new
        if not changed:
            break
    return v, best


class RAVI(MethodBase):
    """R-avi (module docstring)."""

    name = "ravi"

    def check(self, bound: Bound) -> None:
        """Refuse a task without disjoint regions or an env without a region sampler."""
        SampledRegions(bound).check_disjoint(np.random.default_rng([bound.task.seed, 50]))

    def train(self, ctx: TrainContext) -> RunManifest:
        return _Trainer(ctx).run()

    def path_policies(self, policy: PathRollout) -> list[Any]:
        return list(policy.policies)

    def load_policy(self, run_dir: Path, manifest: RunManifest, bound: Bound) -> PathRollout:
        keys = manifest.path_edges or []
        policies = [load_edge_policy(run_dir, manifest.edges[k], algo="ars") for k in keys]
        targets = [bound.pred_fn(bound.graph.region(v)) for v in (manifest.path or [])[1:]]
        return PathRollout(policies, targets, bound.sim.act_dim)


class RAVIPlus(RAVI):
    """The strengthened R-avi (``--method ravi-plus``; module docstring)."""

    name = "ravi-plus"


class _Trainer:
    def __init__(self, ctx: TrainContext):
        self.ctx, self.b, self.m, self.cb = ctx, ctx.bound, ctx.manifest, ctx.callback
        task = self.b.task
        self.cfg: RAVIConfig = task.method_config or RAVIConfig()
        if self.cfg.variant == "reference":
            self.ars: ARSConfig = REFERENCE_ARS
        else:
            self.ars = task.learner if task.train.algo == "ars" else ARSConfig()
        self.regions = SampledRegions(self.b)
        self.regions.check_disjoint(np.random.default_rng([task.seed, 50]))
        g = self.b.graph
        self.pools = {v.id: np.zeros((0, self.b.sim.state_dim)) for v in g.vertices}
        self.pools[g.initial] = self.b.sim.initial_states(
            INITIAL_POOL, np.random.default_rng([task.seed, 1 << 20])
        )
        self.policies: dict[str, Any] = {}
        self.learned: dict[str, LearnResult] = {}  # each option's last ARS result (warm start)
        self.estimates: dict[str, float] = {}  # each option's last SMDP estimate
        self.cut = False  # a round ended early: the budget could not pay for its next option
        self.round: dict[str, dict[str, Any]] = {}  # this round's options: for retries
        self.path: list[Edge] = []  # the last round's greedy path
        self.last_success = 0.0
        self.it = 0
        self.env_steps = 0
        self.wall0 = 0.0

    def rng(self, *key: int) -> np.random.Generator:
        return np.random.default_rng([self.b.task.seed, 51, self.it, *key])

    def resume(self) -> None:
        data = self.m.method_data.get("ravi_state")
        if not isinstance(data, dict):
            return
        try:
            for v, rec in data["pools"].items():
                path = self._file(rec["file"])
                self.pools[int(v)] = check_pool(
                    path, ck.load_array(path, rec["sha256"]), self.b.sim
                )
            self.it, self.env_steps = int(data["iteration"]), int(data["env_steps"])
            self.wall0 = float(data["wall_s"])
            edges = {e.key: e for e in self.b.graph.edges}
            self.path = [edges[k] for k in data["path"]]
            self.last_success = float(data["success"])
            self.estimates = {str(k): float(v) for k, v in data.get("estimates", {}).items()}
            self.cut = bool(data.get("cut", False))
            for k, rec in data.get("warm", {}).items():
                path = self._file(rec["file"])
                t = check_tensors(path, ck.load_tensors(path, rec["sha256"]))
                stat = np.asarray(t.pop("obs_stat"))
                pol = MLPPolicy.from_state(t, rec["architecture"])
                RunningStat.from_array(stat, pol.obs_dim)  # the shape ARS will read it in
                self.learned[edges[k].key] = LearnResult(pol, 0, state={"obs_stat": stat})
        except (KeyError, TypeError, ValueError) as e:
            raise CheckpointError(
                f"{self.ctx.run_dir}: R-avi's saved state does not fit ({e})"
            ) from None

    def _file(self, rel: object):
        """A file of R-avi's saved state, as the record names it: inside the run's ravi/."""
        return layout.method_file(self.ctx.run_dir, rel, ("ravi",))

    def run(self) -> RunManifest:
        self.resume()
        m, cb, g, cfg = self.m, self.cb, self.b.graph, self.cfg
        m.start_mode = "restore"
        m.method_data.update(
            {"learner": "ars", "outer_iterations": cfg.outer_iterations,
             "warm_start": cfg.warm_start, "env_steps_budget": cfg.env_steps}
        )  # fmt: skip
        cb.on_checkpoint(m)
        cb.on_start(self.ctx.run_dir, g, 0)
        t0 = time.perf_counter() - self.wall0
        path = self.path
        while self.it < cfg.outer_iterations and not self.spent():
            p, r = {}, {}
            self.round = {}
            for e in g.edges:
                got = self.train_edge(e)
                if got is None:
                    self.cut = True
                else:
                    self.estimates[e.key] = got
                # the budget ended this round before e: its last round's estimate, if any
                p[e.key] = self.estimates.get(e.key, 0.0)
                r[e.key] = cfg.bonus * p[e.key] if e.dst in g.finals else 0.0
            values, best = value_iteration(g, p, r, cfg.vi_sweeps)
            while values[g.initial] <= 0 and self.retry_given_up(p, r):
                values, best = value_iteration(g, p, r, cfg.vi_sweeps)  # the search again
            try:
                path = self.greedy_path(best)
            except TrainingError:
                self.failed(t0)
                raise
            if not self.spent():  # the next round's start states; none when none follows
                self.sample_along(path)
            self.it += 1
            self.path = path
            row = self.point(path, values, t0)
            self.save_state(t0)
            self.cb.on_curve(row)  # after the checkpoint that covers it
        return self.finish(path, t0)

    def spent(self) -> bool:
        """The budget is used up: reached, or too small for the rest of a round."""
        return self.cut or (self.cfg.env_steps is not None and self.env_steps >= self.cfg.env_steps)

    def left(self) -> float:
        """Counted env steps left in the budget (inf without one)."""
        return math.inf if self.cfg.env_steps is None else self.cfg.env_steps - self.env_steps

    def retry_given_up(self, p: dict[str, float], r: dict[str, float]) -> bool:
        """DiRL's retry rule (``train.edge_retries``, :func:`dirl_cli.methods.edges.retry_budget`),
        ``ravi-plus`` only: when value iteration finds no path of positive value from the
        initial vertex, every option of this round whose ARS gave up before any estimate
        rollout succeeded, with at least two ARS iterations of its round's budget left and
        fewer than ``edge_retries`` retries this round, is trained again from scratch on a
        fresh stream with the episodes left, and estimated again (``p``, ``r`` updated);
        False when none is. The budget's rules hold as for any option training."""
        if self.cfg.variant == "reference" or self.spent():
            return False
        g, per_iter = self.b.graph, 2 * self.ars.directions
        retried = False
        for e in g.edges:
            got = self.round.get(e.key)
            if got is None or got["successes"] or not got["gave_up"]:
                continue
            left = self.cfg.option_episodes - got["episodes"]
            if got["attempt"] >= self.b.task.train.edge_retries or left < 2 * per_iter:
                continue
            est = self.train_edge(e, attempt=got["attempt"] + 1, episodes=left)
            if est is None:  # the budget cannot pay for it: the round ends
                self.cut = True
                return retried
            self.estimates[e.key] = est
            p[e.key] = est
            r[e.key] = self.cfg.bonus * est if e.dst in g.finals else 0.0
            retried = True
        return retried

    def train_edge(self, e: Edge, attempt: int = 0, episodes: int | None = None) -> float | None:
        """Train and estimate one option; None when the budget cannot pay for one ARS
        iteration and its estimate (the round ends there: module docstring). A retry,
        ``attempt`` k > 0 (:meth:`retry_given_up`), learns from scratch on ``episodes``
        from streams of its own, and its record adds the earlier attempts'."""
        cfg, src = self.cfg, e.src
        budget = cfg.option_episodes if episodes is None else episodes
        more = () if attempt == 0 else (attempt,)  # the retry's streams
        start = self.pools[src]
        if not len(start):
            start = self.regions.sample(src, cfg.region_samples, self.rng(e.src, e.dst, 0))
        # the target's own value: no scale rollouts outside the exact budget (the worlds that
        # measure atom scales cannot sample regions, so R-avi refuses them anyway)
        task = edge_task(self.b, e, start, self.b.task.train.steps_per_edge, balance_atoms=False)
        # the most one ARS iteration can count (its rollouts, and a check when it has one),
        # and what the estimate needs: no iteration starts that could pass the budget
        ars, reserve = self.ars, task.horizon  # reserve: at least one estimate rollout
        per_plain = 2 * ars.directions * task.horizon
        per_iter = per_plain + (
            0 if ars.stop_success is None else ars.check_episodes * task.horizon
        )
        if self.left() < per_iter + reserve:  # no room for a check: train without checks
            ars, per_iter = replace(ars, stop_success=None), per_plain
        if self.left() < per_iter + reserve:
            return None
        self.cb.on_edge_start(e, budget, False)
        t0 = time.perf_counter()
        left = self.left()

        by_budget: list[bool] = []

        def until(spent: int, most: int):  # the ARS callback: stop before passing the budget
            def on_iteration(info: dict[str, Any]) -> bool | None:
                if self.cb.on_iteration(e, info) is False:
                    return False
                if spent + info["env_steps"] + most + reserve > left:
                    by_budget.append(True)
                    return False
                return None

            return on_iteration

        res = ars_learn(
            task, ars, self.rng(e.src, e.dst, 1, *more), until(0, per_iter),
            episodes=budget,
            init=self.learned.get(e.key) if cfg.warm_start and not attempt else None,
        )  # fmt: skip
        if by_budget and ars.stop_success is not None:
            # no room for another iteration with a check: the last ones run without checks
            plain = replace(ars, stop_success=None)
            rest = budget - 2 * plain.directions * len(res.log)
            if left - res.env_steps >= per_plain + reserve and rest >= 2 * plain.directions:
                then = ars_learn(
                    task, plain, self.rng(e.src, e.dst, 4, *more),
                    until(res.env_steps, per_plain), episodes=rest, init=res,
                )  # fmt: skip
                res = LearnResult(then.policy, res.env_steps + then.env_steps,
                                  res.log + then.log, then.state)  # fmt: skip
        self.learned[e.key] = res
        # the estimate's rollouts, fewer when the budget ends here (each counts <= H steps)
        n = int(min(cfg.smdp_rollouts, (left - res.env_steps) // task.horizon))
        disc, reached, steps = _rollouts(
            task, res.policy, n, self.rng(e.src, e.dst, 2, *more), cfg.gamma
        )
        self.env_steps += res.env_steps + steps
        self.policies[e.key] = res.policy
        succ = int((disc > 0).sum())
        tensors, arch = res.policy.to_state()
        rec = EdgeRecord(
            status="done", src=e.src, dst=e.dst,
            target=to_text(self.b.graph.target(e)), safety=e.safety.text(),
            estimate=succ / n, successes=succ, episodes=n, ci95=list(wilson_interval(succ, n)),
            cost=0.0 - math.log(succ / n) if succ else None,
            train_env_steps=int(res.env_steps), estimate_env_steps=int(steps),
            env_steps=int(res.env_steps + steps), iterations=len(res.log),
            wall_s=round(time.perf_counter() - t0, 3), start_path=[],
            start_states=len(start), reached_states=len(reached), architecture=arch,
            weights=layout.edge_weights(e.key), weights_sha256="",
            states=layout.edge_states(e.key), states_sha256="", log=layout.edge_log(e.key),
        )  # fmt: skip
        log = res.log
        before = self.round.get(e.key) if attempt else None
        if before is not None:  # a retry: the earlier attempts' steps and log rows in front
            old: EdgeRecord = before["record"]
            rec.retries = [*old.retries, {
                "attempt": attempt - 1, "stop": before["stop"],
                "iterations": old.iterations - sum(x["iterations"] for x in old.retries),
                "env_steps": old.env_steps - sum(x["env_steps"] for x in old.retries),
            }]  # fmt: skip
            stop = stop_reason(res.log, max(1, budget // (2 * ars.directions)))
            rec.stop, rec.stop_rule = stop.text, stop.rule.value
            rec.env_steps += old.env_steps
            rec.train_env_steps += old.train_env_steps
            rec.estimate_env_steps += old.estimate_env_steps
            rec.iterations += old.iterations
            rec.wall_s = round(rec.wall_s + old.wall_s, 3)
            log = before["log"] + [{**x, "attempt": attempt} for x in res.log]
        self.round[e.key] = {
            "attempt": attempt, "successes": succ, "record": rec, "log": log,
            "gave_up": bool(res.log and res.log[-1].get("gave_up")),
            "stop": stop_reason(res.log, max(1, budget // (2 * ars.directions))).text,
            "episodes": cfg.option_episodes - budget + 2 * ars.directions * len(res.log),
        }  # fmt: skip
        self.cb.on_edge_trained(e, rec, EdgeFiles(tensors, reached, log))
        self.m.edges[e.key] = rec
        self.cb.on_edge_end(e, rec)
        return float(disc.mean())

    def greedy_path(self, best: dict[int, Edge | None]) -> list[Edge]:
        g, u, path = self.b.graph, self.b.graph.initial, []
        while u not in g.finals:
            e = best.get(u)
            if e is not None and e.key not in self.policies:  # untrained (budget): the best trained
                trained = [t for t in g.outgoing(u) if t.key in self.policies]
                e = max(trained, key=lambda t: self.estimates.get(t.key, 0.0), default=None)
            if e is None or len(path) > len(g.vertices):
                raise TrainingError(f"R-avi: the greedy policy has no way on from u{u}")
            path.append(e)
            u = e.dst
        return path

    def sample_along(self, path: list[Edge]) -> None:
        for e in path:
            start = self.pools[e.src]
            if not len(start):
                return  # nothing reached this region yet
            task = edge_task(
                self.b, e, start, self.b.task.train.steps_per_edge, balance_atoms=False
            )
            n = int(min(self.cfg.sample_rollouts, self.left() // task.horizon))
            if n < 1:
                return
            _, reached, steps = _rollouts(
                task, self.policies[e.key], n, self.rng(e.src, e.dst, 3), self.cfg.gamma
            )
            self.env_steps += steps
            pool = np.concatenate([self.pools[e.dst], reached])
            self.pools[e.dst] = pool[-POOL_CAP:]

    def path_policy(self, path: list[Edge]) -> PathRollout:
        targets = [self.b.pred_fn(self.b.graph.region(e.dst)) for e in path]
        return PathRollout([self.policies[e.key] for e in path], targets, self.b.sim.act_dim)

    def point(self, path: list[Edge], values: dict[int, float], t0: float) -> dict[str, Any]:
        """The curve row of the greedy path's policy (``last_success`` is its success)."""
        from dirl_cli.task.rollouts import curve_row, default_horizon, judge, rollout

        pol = self.path_policy(path)
        n = self.cfg.eval_episodes
        horizon = default_horizon(self.b)
        rng = np.random.default_rng([self.b.task.seed, 52, self.it])
        traj, stages, lengths = rollout(self.b, pol, n, horizon, rng)
        wins = int(judge(self.b, traj, lengths).sum())
        self.last_success = wins / n
        return curve_row(
            self.env_steps,
            wins,
            n,
            round(time.perf_counter() - t0, 3),
            iteration=self.it,
            reach_final=float((stages[:, -1] >= len(path)).mean()),
            path=[self.b.graph.initial, *(e.dst for e in path)],
            value=values[self.b.graph.initial],
            horizon=horizon,
        )

    def save_state(self, t0: float) -> None:
        files = RunFiles(arrays={layout.region_pool(v): p for v, p in self.pools.items()})
        warm: dict[str, dict[str, Any]] = {}
        if self.cfg.warm_start:  # what the next round's ARS continues from
            for k, res in self.learned.items():
                tensors, arch = res.policy.to_state()
                f = layout.warm_start(k)
                files.tensors[f] = tensors | {"obs_stat": (res.state or {})["obs_stat"]}
                warm[k] = {"file": f, "architecture": arch}
        self.cb.on_files(files)
        for rec in warm.values():
            rec["sha256"] = files.sha256[rec["file"]]
        self.m.method_data["ravi_state"] = {
            "iteration": self.it,
            "env_steps": self.env_steps,
            "wall_s": round(time.perf_counter() - t0, 3),
            "path": [e.key for e in self.path],
            "success": self.last_success,
            "estimates": dict(self.estimates),
            "cut": self.cut,
            "pools": {
                str(v): {"file": f, "sha256": files.sha256[f]}
                for v, f in ((v, layout.region_pool(v)) for v in self.pools)
            },
            "warm": warm,
        }
        self.m.total_env_steps = self.env_steps
        self.cb.on_checkpoint(self.m)

    def failed(self, t0: float) -> None:
        """Save the outcome of a run that ends without a greedy path: its counted env steps
        (every option it trained), status ``failed``."""
        m = self.m
        m.path, m.path_edges, m.path_lower_bound = None, None, None
        m.total_env_steps = self.env_steps
        m.search_wall_s = round(time.perf_counter() - t0, 3)
        m.status = "failed"
        self.cb.on_checkpoint(m)
        self.cb.on_finish(m)

    def finish(self, path: list[Edge], t0: float) -> RunManifest:
        m = self.m
        if not path:
            self.failed(t0)
            raise TrainingError("R-avi: no round ran, so there is no greedy path")
        m.path = [self.b.graph.initial, *(e.dst for e in path)]
        m.path_edges = [e.key for e in path]
        m.path_lower_bound = None
        m.total_env_steps = self.env_steps
        m.search_wall_s = round(time.perf_counter() - t0, 3)
        m.method_data["final_success"] = self.last_success
        m.method_data["stopped"] = "env_steps" if self.spent() else "outer_iterations"
        m.status = "complete"
        self.cb.on_checkpoint(m)
        self.cb.on_finish(m)
        return m
