"""How much of SPECTRL's and TLTL's counted env steps come after a rollout already
satisfied the spec, and after its first wall hit (docs/baselines.md, "What DiRL's edges
have that most baselines do not").

    python benchmarks/full_horizon.py specs/rooms9/phi2.yaml --method spectrl \
        --seeds 0-4 --budget 110007

Every SPECTRL/TLTL rollout (training and the evaluations that select the policy, all
counted) runs the full horizon H. This trains the method as ``dirl compare --budget``
does (the method's settings under an env-step budget) while recording every rollout of
the rooms simulator, and prints per seed: the env steps recorded (they must equal the
run's), the share of rollouts whose trajectory some prefix of satisfies the spec (the
spec's Boolean monitor, as the success test), the share of counted steps taken after the
first state at which the prefix satisfied it (what a rule "end a rollout at success"
would not have counted), and the share taken after a rollout's first wall hit (a step
with a non-zero speed that did not move: what the references' "a wall ends the episode"
would not have counted), and the success of the returned policy on 1000 fresh rollouts
at the task's eval horizon (``dirl eval``'s, seed 0). It measures counting; running it
again with the budget raised by the steps after success gives what those steps buy when
spent on more full-length rollouts (a bound on what ending at success could give, not
that rule itself).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

from dirl_cli.envs.rooms.sim import RoomsSim
from dirl_cli.lifecycle.evaluate import evaluate, load_run
from dirl_cli.lifecycle.train import override, train
from dirl_cli.spec.ast import atoms
from dirl_cli.spec.semantics import monitor
from dirl_cli.task.bind import bind_task
from dirl_cli.task.config import load_task


class Recorder:
    """Wraps RoomsSim.reset/step for the whole process: each reset starts a batch of
    rollouts; their states and whether each step was blocked are kept until the next."""

    def __init__(self, spec, fns):
        self.spec, self.fns = spec, fns
        self.batch: list[np.ndarray] = []
        self.blocked: list[np.ndarray] = []
        self.totals = dict(rollouts=0, satisfied=0, steps=0, after_success=0, hit=0, after_hit=0)

    def flush(self) -> None:
        if len(self.batch) < 2 or not self.fns:
            self.batch, self.blocked = [], []
            return
        traj = np.stack(self.batch, axis=1)  # (n, steps + 1, 2)
        blocked = np.stack(self.blocked, axis=1)  # (n, steps)
        n, length, _ = traj.shape
        steps = length - 1
        flat = traj.reshape(-1, 2)
        vals = {a: (self.fns[a](flat) > 0).reshape(n, length) for a in atoms(self.spec)}
        t = self.totals
        t["rollouts"] += n
        t["steps"] += n * steps
        for i in range(n):
            e = monitor(self.spec, {a: v[i] for a, v in vals.items()}, length)
            if e.any():
                t["satisfied"] += 1
                t["after_success"] += steps - int(np.argmax(e))  # steps after state s_j
            if blocked[i].any():
                t["hit"] += 1
                t["after_hit"] += steps - 1 - int(np.argmax(blocked[i]))  # after the hit
        self.batch, self.blocked = [], []


CURRENT: list[Recorder] = []  # the recorder of the run in progress


def install() -> None:
    """Wrap RoomsSim.reset and .step (once) to feed the current recorder."""
    reset, step = RoomsSim.reset, RoomsSim.step

    def wrapped_reset(sim, states):
        CURRENT[-1].flush()
        out = reset(sim, states)
        CURRENT[-1].batch.append(out.copy())
        return out

    def wrapped_step(sim, actions, active=None):
        before = sim._states.copy()
        out = step(sim, actions, active)
        speed = np.abs(np.clip(np.asarray(actions, dtype=np.float64)[:, 0], -1, 1))
        CURRENT[-1].batch.append(out.copy())
        CURRENT[-1].blocked.append((speed > 0) & (out == before).all(axis=1))
        return out

    RoomsSim.reset, RoomsSim.step = wrapped_reset, wrapped_step


def seeds(text: str) -> list[int]:
    """``0-4`` or ``0,2`` as dirl's own commands read them."""
    from dirl_cli.cli.common import int_list

    return int_list(text, "--seeds")


def main(argv: list[str]) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("task", type=Path)
    ap.add_argument("--method", choices=("spectrl", "tltl"), required=True)
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--budget", type=int, required=True, help="env steps (as --budget N)")
    ap.add_argument("--out", type=Path, default=Path("/tmp/full-horizon"))
    args = ap.parse_args(argv)
    print("| seed | env steps (run / recorded) | rollouts satisfied | steps after success |"
          " rollouts with a wall hit | steps after the first wall hit | final success |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    install()
    for seed in seeds(args.seeds):
        task = override(load_task(args.task), method=args.method, seed=seed)
        task = dataclasses.replace(task, method_config=task.method_config.budgeted(args.budget))
        bound = bind_task(task)
        rec = Recorder(task.spec, bound.fns)
        bound.close()
        CURRENT[:] = [rec]
        run = args.out / f"{args.task.parent.name}-{args.task.stem}-{args.method}-s{seed}"
        m = train(task, run)
        rec.flush()
        t = dict(rec.totals)
        CURRENT[:] = [Recorder(task.spec, {})]  # the evaluation's rollouts are not recorded
        done = load_run(run)
        try:
            final = evaluate(done, 1000, seed=0).rate
        finally:
            done.close()
        print(
            f"| {seed} | {m.total_env_steps:,} / {t['steps']:,} | "
            f"{t['satisfied'] / t['rollouts']:.3f} of {t['rollouts']:,} | "
            f"{t['after_success'] / t['steps']:.3f} | {t['hit'] / t['rollouts']:.3f} | "
            f"{t['after_hit'] / t['steps']:.3f} | {final:.3f} |"
        )


if __name__ == "__main__":
    main(sys.argv[1:])
