"""Time ARS on single 9-rooms edges over seeds: iterations, env steps, wall time, success.

    python benchmarks/ars_edge.py                          # the obstacle edge, seeds 0 1 2
    python benchmarks/ars_edge.py --edge plain             # or nonin
    python benchmarks/ars_edge.py --horizon 20             # the paper's edge length
    python benchmarks/ars_edge.py --set step_size=1.0      # any ARSConfig field
    python benchmarks/ars_edge.py --set stop_success=None --episodes 60000   # no early stop
    python benchmarks/ars_edge.py --sweep-safety --seeds 0 1 2 3 4 5 --jobs 2
    python benchmarks/ars_edge.py --profile --set stop_success=None --episodes 30000

Edges (9-rooms: 3 x 3 rooms, doors (0,1)-(1,1), (0,2)-(1,2), (1,1)-(2,1) closed):
  obstacle  start box of (0,0) -> reach(2,0) & avoid(1,0), ensuring avoid(1,0)
  plain     start box of (0,0) -> reach(0,1)
  nonin     centre box of (2,0) -> reach(2,1), needs_step
Training starts from a pool of stored states (5000 for the start box, as train.py's
initial pool; 500 for nonin, as a previous edge's reached states). Success is estimated
on ``--eval`` rollouts from *fresh* states of the same distribution; those rollouts are
not counted in env steps. ``--jobs 2`` runs seeds in parallel (wall times then share
the cores).
"""

from __future__ import annotations

import argparse
import ast
import cProfile
import dataclasses
import io
import json
import pstats
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dirl_cli.algos.ars import ARSConfig, evaluate_success, learn
from dirl_cli.envs.edge import EdgeTask
from dirl_cli.envs.rooms.envdef import RoomsEnvDef
from dirl_cli.envs.rooms.predicates import REGISTRY
from dirl_cli.envs.rooms.sim import RoomsSim

ROOMS9 = RoomsEnvDef(
    grid=(3, 3), blocked_doors=(((0, 1), (1, 1)), ((0, 2), (1, 2)), ((1, 1), (2, 1)))
)

# name -> EdgeTask fields; the first is EdgeTask's default
SAFETY_DESIGNS: dict[str, dict] = {
    "end+absorb (default)": {},
    "end+absorb, -20 once": dict(violation_penalty=-20.0),
    "end, no penalty": dict(absorb_violation=False),
    "end, -50 once": dict(absorb_violation=False, violation_penalty=-50.0),
    "end, -100 once": dict(absorb_violation=False, violation_penalty=-100.0),
    "end, -1000 once": dict(absorb_violation=False, violation_penalty=-1000.0),
    "go on, no penalty": dict(end_on_violation=False),
    "go on, -5/step after": dict(end_on_violation=False, unsafe_penalty=-5.0),
    "go on, -20/step after": dict(end_on_violation=False, unsafe_penalty=-20.0),
}


def _pred(name: str, r: int, c: int):
    return REGISTRY.get(name).bind((r, c), ROOMS9)


def _true(obs: np.ndarray) -> np.ndarray:
    return np.full(len(obs), np.inf)


def make_task(
    edge: str, horizon: int, rng: np.random.Generator, pool: int | None = None, **task_kw
) -> EdgeTask:
    """One of the benchmark's edges, with a start pool of ``pool`` states drawn by ``rng``."""
    sim = RoomsSim(ROOMS9)
    if edge == "obstacle":
        goal, safe = _pred("reach", 2, 0), _pred("avoid", 1, 0)

        def target(obs):
            return np.minimum(goal(obs), safe(obs))

        starts = sim.initial_states(pool or 5000, rng)
        return EdgeTask(sim, starts, target, safe, None, horizon, False, name=edge, **task_kw)
    if edge == "plain":
        starts = sim.initial_states(pool or 5000, rng)
        return EdgeTask(
            sim, starts, _pred("reach", 0, 1), _true, None, horizon, False, name=edge, **task_kw
        )
    if edge == "nonin":
        starts = rng.uniform([23.0, 3.0], [25.0, 5.0], size=(pool or 500, 2))
        return EdgeTask(
            sim, starts, _pred("reach", 2, 1), _true, None, horizon, True, name=edge, **task_kw
        )
    raise ValueError(f"unknown edge {edge!r}")


def run_one(
    edge: str,
    seed: int,
    horizon: int,
    cfg: ARSConfig,
    episodes: int | None,
    task_kw: dict,
    eval_episodes: int,
) -> dict:
    task = make_task(edge, horizon, np.random.default_rng([seed, 1]), **task_kw)
    t0 = time.perf_counter()
    res = learn(task, cfg, np.random.default_rng(seed), episodes=episodes)
    wall = time.perf_counter() - t0
    fresh = make_task(
        edge, horizon, np.random.default_rng([seed, 2]), pool=eval_episodes, **task_kw
    )
    rate, _ = evaluate_success(res.policy, fresh, eval_episodes, np.random.default_rng([seed, 3]))
    checks = [r for r in res.log if "check_success" in r]
    return {
        "edge": edge,
        "seed": seed,
        "horizon": horizon,
        "iterations": len(res.log),
        "env_steps": res.env_steps,
        "wall_s": round(wall, 3),
        "success": rate,
        "checks": len(checks),
        "check_episodes": sum(r["check_episodes"] for r in checks),
    }


def _parse_set(items: list[str]) -> dict:
    out = {}
    for item in items:
        key, _, text = item.partition("=")
        try:
            out[key] = ast.literal_eval(text)
        except (ValueError, SyntaxError):
            out[key] = text
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--edge", default="obstacle", choices=["obstacle", "plain", "nonin"])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--horizon", type=int, default=21)
    ap.add_argument(
        "--episodes", type=int, default=None, help="training budget (default: the config's)"
    )
    ap.add_argument(
        "--set", nargs="*", default=[], metavar="FIELD=VALUE", help="ARSConfig overrides"
    )
    ap.add_argument("--eval", type=int, default=500, help="fresh rollouts that estimate success")
    ap.add_argument("--sweep-safety", action="store_true", help="compare the safety designs")
    ap.add_argument("--jobs", type=int, default=1, help="seeds run in parallel processes")
    ap.add_argument(
        "--profile", action="store_true", help="cProfile the first seed, top 15 by tottime"
    )
    ap.add_argument("--json", action="store_true", help="one JSON row per run")
    args = ap.parse_args(argv)
    cfg = dataclasses.replace(ARSConfig(), **_parse_set(args.set))

    if args.profile:
        prof = cProfile.Profile()
        prof.enable()
        row = run_one(args.edge, args.seeds[0], args.horizon, cfg, args.episodes, {}, args.eval)
        prof.disable()
        print(json.dumps(row))
        out = io.StringIO()
        pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(15)
        print(out.getvalue())
        return

    designs = SAFETY_DESIGNS if args.sweep_safety else {"default": {}}
    for name, kw in designs.items():
        jobs = [(args.edge, s, args.horizon, cfg, args.episodes, kw, args.eval) for s in args.seeds]
        if args.jobs > 1:
            with ProcessPoolExecutor(args.jobs) as ex:
                rows = list(ex.map(run_one, *zip(*jobs, strict=True)))
        else:
            rows = [run_one(*j) for j in jobs]
        for row in rows:
            if args.json:
                print(json.dumps({"design": name, **row}), flush=True)
            else:
                print(
                    f"{name:22s} seed {row['seed']:2d}: iterations {row['iterations']:4d}  "
                    f"env steps {row['env_steps']:8d}  wall {row['wall_s']:6.2f} s  "
                    f"success {row['success']:.4f}  (checks {row['checks']})",
                    flush=True,
                )
        solved = sum(r["success"] >= 1.0 for r in rows)
        print(
            f"{name:22s} solved {solved}/{len(rows)}  mean success "
            f"{np.mean([r['success'] for r in rows]):.4f}  mean iterations "
            f"{np.mean([r['iterations'] for r in rows]):.0f}  mean env steps "
            f"{np.mean([r['env_steps'] for r in rows]):.0f}  mean wall "
            f"{np.mean([r['wall_s'] for r in rows]):.2f} s",
            flush=True,
        )


if __name__ == "__main__":
    main()
