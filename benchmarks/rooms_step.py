"""CPU of one batched rooms step at ARS's batch (24 rollouts), by part, in one or two trees
(docs/benchmarks.md, "Rooms: CPU per env step, third pass").

    python benchmarks/rooms_step.py                      # this tree
    nice -n 10 python benchmarks/rooms_step.py --base BASE --runs 3

Each tree runs in a fresh process (``PYTHONPATH`` = the tree) that builds 16-rooms blocked
edges by hand (target ``reach(1, 1)``, its route reward; safety ``true then true``,
``always avoid(0, 1)``, ``avoid(0, 1) then true``), steps 24 episodes of each 40 times with
fixed heading actions, and keeps the least CPU per step (``time.process_time``) over 300
repetitions: the step's own cost, with as little of the shared machine's load as a
repetition escapes. Alone: ``RoomsSim.step`` (with a mask of active rows, as the edge env
steps it), the box value of ``reach(1, 1)`` and the route reward given it, on 24 states
that take a detour. With ``--base`` the trees alternate, ``--runs`` times; each number is
the median over the runs (us per call of 24 rows).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TASK = "dirl_cli/data/specs/rooms16-blocked/phi5.yaml"
N, STEPS, REPS = 24, 40, 300


def child() -> dict[str, float]:
    """This tree's least CPU per call, in us, of each part."""
    import time

    import numpy as np

    from dirl_cli.algos.nets import heading
    from dirl_cli.envs.edge import EdgeTask, EdgeVecEnv
    from dirl_cli.envs.rooms import route
    from dirl_cli.envs.rooms.predicates import CentreBoxValue
    from dirl_cli.envs.rooms.sim import RoomsSim, RoomsWorld
    from dirl_cli.predicates.bind import ConstValue
    from dirl_cli.task.config import load_task

    world = RoomsWorld(load_task(ROOT / TASK).env)

    def box(room, sign=1.0):
        return CentreBoxValue(*world.centre_box(room), sign)

    def least(step) -> float:
        best = float("inf")
        for rep in range(REPS):
            start = step(rep, None)
            t0 = time.process_time()
            for t in range(STEPS):
                step(rep, t)
            best = min(best, (time.process_time() - t0) / STEPS)
            del start
        return 1e6 * best

    rng = np.random.default_rng(0)
    starts = world.sample_initial(200, rng)
    actions = heading(rng.standard_normal((STEPS, N, 2)) * 0.7 + np.array([0.5, 0.4]))
    target, avoid, true = box((1, 1)), box((0, 1), -1.0), ConstValue(np.inf)
    out: dict[str, float] = {}
    for name, first, second in (
        ("edge step, true then true", true, true),
        ("edge step, always avoid", avoid, None),
        ("edge step, avoid then true", avoid, true),
    ):
        task = EdgeTask(sim=RoomsSim(world), start_states=starts, target=target,
                        safe_first=first, safe_second=second, horizon=STEPS, needs_step=True,
                        reach_reward=route.route_shaped(world, target,
                                                        first if second is None else None))  # fmt: skip
        env = EdgeVecEnv(task, N)

        def step(rep, t, env=env):
            if t is None:
                return env.reset(np.random.default_rng(rep % 3))
            return env.step(actions[t])

        out[name] = least(step)
    sim = RoomsSim(world)
    active = np.ones(N, dtype=bool)
    active[:3] = False

    def sim_step(rep, t):
        return sim.reset(starts[:N]) if t is None else sim.step(actions[t], active)

    out["simulator step"] = least(sim_step)
    shaped = route.route_shaped(world, target, None)
    pts = rng.uniform(world.low, world.high, (5000, 2))
    pts = pts[world.is_free(pts)][:N]
    value = target(pts)
    if shaped.given_target(pts, value) is value:
        sys.exit("rooms_step.py: the route reward's states take no detour")
    out["box value"] = least(lambda rep, t: target(pts))
    out["route reward, given the box value"] = least(lambda rep, t: shaped.given_target(pts, value))
    return out


def main() -> None:
    if sys.argv[1:] == ["--child"]:
        print(json.dumps(child()))
        return
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", type=Path, help="a second code tree, run alternately")
    ap.add_argument("--runs", type=int, default=1)
    args = ap.parse_args()
    trees = {"this": ROOT} | ({"base": args.base.resolve()} if args.base else {})
    rows: dict[str, list[dict]] = {name: [] for name in trees}
    for _ in range(args.runs):
        for name, tree in trees.items():
            env = dict(os.environ, PYTHONPATH=str(tree), OMP_NUM_THREADS="1")
            done = subprocess.run([sys.executable, __file__, "--child"], env=env, check=True,
                                  capture_output=True, text=True)  # fmt: skip
            rows[name].append(json.loads(done.stdout))
    parts = list(rows["this"][0])
    med = {n: {p: statistics.median(r[p] for r in rs) for p in parts} for n, rs in rows.items()}
    print(f"us per call of {N} rows (least of {REPS} repetitions, median of {args.runs} runs):")
    for p in parts:
        cells = [f"{n} {med[n][p]:.2f}" for n in trees]
        ratio = f", this / base {med['this'][p] / med['base'][p]:.3f}" if "base" in med else ""
        print(f"  {p}: {', '.join(cells)}{ratio}")


if __name__ == "__main__":
    main()
