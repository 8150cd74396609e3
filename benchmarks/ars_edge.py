"""Time ARS on single rooms edges, over seeds: iterations, env steps, wall time, success.

    python benchmarks/ars_edge.py                      # the 9-rooms obstacle edge, 3 seeds
    python benchmarks/ars_edge.py --edge plain --seeds 0 1 2
    python benchmarks/ars_edge.py --horizon 20         # the paper's edge length
    python benchmarks/ars_edge.py --no-stop --episodes 60000   # no early stop
    python benchmarks/ars_edge.py --sweep-safety       # compare safety-penalty designs
    python benchmarks/ars_edge.py --profile            # cProfile of one run, top lines

Edges (9-rooms, ORIGINAL.md's geometry):
  obstacle  start box of (0,0) -> reach(2,0) & avoid(1,0), ensuring avoid(1,0)
  plain     start box of (0,0) -> reach(0,1)
  nonin     centre box of (2,0) -> reach(2,1), needs_step
Success is estimated on 500 fresh rollouts of the returned policy (not counted).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import pstats
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dirl_cli.algos.ars import ARSConfig, evaluate_success, learn  # noqa: E402
from dirl_cli.envs.edge import EdgeTask  # noqa: E402

ROOMS9_BLOCKED = (((0, 1), (1, 1)), ((0, 2), (1, 2)), ((1, 1), (2, 1)))


# ---------------------------------------------------------------- a stand-in rooms world
class _StandInRooms:
    """A minimal batched rooms world (ORIGINAL.md geometry), used until dirl_cli.envs.rooms exists."""

    obs_dim = act_dim = state_dim = 2
    act_low = -np.ones(2)
    act_high = np.ones(2)
    can_restore = True

    def __init__(self, grid=(3, 3), blocked=ROOMS9_BLOCKED):
        self.grid = grid
        rows, cols = grid
        # open[axis][r, c]: the door from room (r, c) to the next room along that axis
        self.open = [np.ones((rows, cols), bool), np.ones((rows, cols), bool)]
        self.open[0][-1, :] = False
        self.open[1][:, -1] = False
        for a, b in blocked:
            (r0, c0), (r1, c1) = sorted([tuple(a), tuple(b)])
            self.open[0 if r1 != r0 else 1][r0, c0] = False
        self.hi = np.array([10.0 * rows - 2.0, 10.0 * cols - 2.0])
        self.s = np.zeros((0, 2))

    def initial_states(self, n, rng):
        return rng.uniform(3.0, 5.0, size=(n, 2))

    def reset(self, states):
        self.s = np.array(states, dtype=np.float64)
        return self.s.copy()

    def _free(self, p):
        inb = np.all((p >= 0.0) & (p <= self.hi), axis=1)
        q = np.clip(p, 0.0, self.hi)
        k = np.minimum(np.floor(q / 10.0).astype(int), np.array(self.grid) - 1)
        loc = q - 10.0 * k
        wall = loc > 8.0
        in_door = (loc >= 3.0) & (loc <= 5.0)
        room = ~wall[:, 0] & ~wall[:, 1]
        door0 = wall[:, 0] & in_door[:, 1] & self.open[0][k[:, 0], k[:, 1]]
        door1 = wall[:, 1] & in_door[:, 0] & self.open[1][k[:, 0], k[:, 1]]
        return inb & (room | door0 | door1)

    @staticmethod
    def _segment(x):
        # 2k: inside room band k ([10k, 10k+8]); 2k+1: inside the wall band after it
        return 2 * np.floor(x / 10.0) + (x - 10.0 * np.floor(x / 10.0) > 8.0)

    def step(self, actions, active=None):
        a = np.clip(actions, -1.0, 1.0)
        theta = a[:, 1] * (np.pi / 2)
        d = np.stack([a[:, 0] * np.cos(theta), a[:, 0] * np.sin(theta)], axis=1)
        s, new = self.s, self.s + d
        ok = self._free(new)
        for ax in (0, 1):  # a crossed room/wall boundary must be crossed inside the door
            z0, z1 = self._segment(s[:, ax]), self._segment(new[:, ax])
            crossed = z0 != z1
            if crossed.any():
                zm = np.minimum(z0, z1)
                line = np.where(zm % 2 == 0, 5.0 * zm + 8.0, 5.0 * (zm + 1))
                with np.errstate(divide="ignore", invalid="ignore"):
                    t = (line - s[:, ax]) / d[:, ax]
                    other = s[:, 1 - ax] + t * d[:, 1 - ax]
                    loc = other - 10.0 * np.floor(other / 10.0)
                ok &= ~crossed | ((loc >= 3.0) & (loc <= 5.0))
        if active is not None:
            ok &= active
        self.s = np.where(ok[:, None], new, s)
        return self.s.copy()

    def get_states(self):
        return self.s.copy()

    def close(self):
        pass


def _standin_reach(r, c):
    low = np.array([10.0 * r + 3.0, 10.0 * c + 3.0])
    high = low + 2.0

    def f(obs):
        m = np.minimum(obs - low, high - obs)
        inside = np.min(m, axis=1)
        return np.where(inside > 0, inside, np.minimum(m, 0.0).sum(axis=1))

    return f


# ---------------------------------------------------------------- the real modules, if there
def make_world():
    """(sim, reach(r, c) -> QuantFn, source) from dirl_cli's rooms modules or the stand-in."""
    try:
        from dirl_cli.envdefs import RoomsEnvDef
        from dirl_cli.envs.rooms import RoomsSim
        from dirl_cli.predicates.rooms import REGISTRY

        envdef = RoomsEnvDef(grid=(3, 3), blocked_doors=ROOMS9_BLOCKED)
        sim = RoomsSim(envdef)
        reach_decl = REGISTRY.get("reach")
        return sim, (lambda r, c: reach_decl.bind((r, c), envdef)), "dirl_cli.envs.rooms"
    except ImportError:
        return _StandInRooms(), _standin_reach, "stand-in"


def _true(obs):
    return np.full(len(obs), np.inf)


def make_task(edge: str, horizon: int, rng: np.random.Generator, **task_kw) -> EdgeTask:
    sim, reach, _ = make_world()
    if edge == "obstacle":
        goal, obst = reach(2, 0), reach(1, 0)

        def avoid(obs):
            return -obst(obs)

        def target(obs):
            return np.minimum(goal(obs), avoid(obs))

        return EdgeTask(sim, sim.initial_states(1000, rng), target, avoid, None, horizon,
                        needs_step=False, name="obstacle", **task_kw)
    if edge == "plain":
        return EdgeTask(sim, sim.initial_states(1000, rng), reach(0, 1), _true, None, horizon,
                        needs_step=False, name="plain", **task_kw)
    if edge == "nonin":
        starts = rng.uniform([23.0, 3.0], [25.0, 5.0], size=(1000, 2))
        return EdgeTask(sim, starts, reach(2, 1), _true, None, horizon,
                        needs_step=True, name="nonin", **task_kw)
    raise ValueError(edge)


def run_one(edge, seed, horizon, cfg, episodes=None, task_kw=None, eval_episodes=500):
    task = make_task(edge, horizon, np.random.default_rng(10_000 + seed), **(task_kw or {}))
    t0 = time.perf_counter()
    res = learn(task, cfg, np.random.default_rng(seed), episodes=episodes)
    wall = time.perf_counter() - t0
    # success is judged on the paper's/original's edge with its own horizon
    rate, _ = evaluate_success(res.policy, task, eval_episodes, np.random.default_rng(99 + seed))
    return {
        "edge": edge, "seed": seed, "horizon": horizon, "iterations": len(res.log),
        "env_steps": res.env_steps, "wall_s": round(wall, 3), "success": rate,
        "train_success_last": res.log[-1]["success_rate"],
    }


SAFETY_DESIGNS = {
    "end, no penalty": dict(end_on_violation=True, violation_penalty=0.0),
    "end, -100 once": dict(end_on_violation=True, violation_penalty=-100.0),
    "end, -1000 once": dict(end_on_violation=True, violation_penalty=-1000.0),
    "go on, -1/step after": dict(end_on_violation=False, violation_penalty=0.0, unsafe_penalty=-1.0),
    "go on, -5/step after": dict(end_on_violation=False, violation_penalty=0.0, unsafe_penalty=-5.0),
    "go on, -20/step after": dict(end_on_violation=False, violation_penalty=0.0, unsafe_penalty=-20.0),
    "go on, no penalty": dict(end_on_violation=False, violation_penalty=0.0),
}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--edge", default="obstacle", choices=["obstacle", "plain", "nonin"])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--horizon", type=int, default=21)
    ap.add_argument("--episodes", type=int, default=None, help="training episodes (budget)")
    ap.add_argument("--no-stop", action="store_true", help="disable the early stop")
    ap.add_argument("--step-size", type=float, default=None)
    ap.add_argument("--sweep-safety", action="store_true")
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--json", action="store_true", help="one JSON row per run")
    args = ap.parse_args(argv)

    cfg = ARSConfig()
    if args.no_stop:
        cfg.stop_success = None
    if args.step_size is not None:
        cfg.step_size = args.step_size
    print(f"# world: {make_world()[2]}", flush=True)

    if args.profile:
        prof = cProfile.Profile()
        prof.enable()
        row = run_one(args.edge, args.seeds[0], args.horizon, cfg, args.episodes)
        prof.disable()
        print(row)
        out = io.StringIO()
        pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(15)
        print(out.getvalue())
        return

    designs = SAFETY_DESIGNS if args.sweep_safety else {"default": {}}
    for name, kw in designs.items():
        rows = []
        for seed in args.seeds:
            row = run_one(args.edge, seed, args.horizon, cfg, args.episodes, kw)
            rows.append(row)
            if args.json:
                print(json.dumps({"design": name, **row}), flush=True)
            else:
                print(f"{name:24s} seed {seed}: iterations {row['iterations']:4d}  "
                      f"env steps {row['env_steps']:8d}  wall {row['wall_s']:6.2f} s  "
                      f"success {row['success']:.3f}", flush=True)
        solved = sum(r["success"] >= 1.0 for r in rows)
        print(f"{name:24s} solved {solved}/{len(rows)}  median steps "
              f"{int(np.median([r['env_steps'] for r in rows]))}  mean wall "
              f"{np.mean([r['wall_s'] for r in rows]):.2f} s", flush=True)


if __name__ == "__main__":
    main()
