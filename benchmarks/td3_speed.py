"""Gradient steps per second of TD3's updates: this tree against a git revision, interleaved.

Each round trains the same rooms edge (2 x 2 rooms, reach (1, 0), 20-step episodes) with the
paper's TD3 settings (256 x 256 networks, batch 256, one gradient step per env step) once with
``dirl_cli/algos/td3.py`` as it is at ``--baseline`` and once with the working tree's, and
prints gradient steps per second of update time (the learner's own ``train_s``), so both see
the same load on a shared machine. With ``--cpu`` (the default) the learner's clock is the
process's CPU time (``time.process_time``, torch on one thread), which other processes on a
busy machine disturb far less than wall time.

    python benchmarks/td3_speed.py --baseline HEAD --rounds 3 --episodes 150
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def load_revision(rev: str):
    """``dirl_cli.algos.td3`` as it is at git revision ``rev``, as a separate module."""
    text = subprocess.run(
        ["git", "-C", str(ROOT), "show", f"{rev}:dirl_cli/algos/td3.py"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    path = Path(tempfile.mkdtemp()) / "td3_baseline.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location("td3_baseline", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def edge(rng: np.random.Generator):
    from dirl_cli.envs.edge import EdgeTask
    from dirl_cli.envs.rooms.envdef import RoomsEnvDef
    from dirl_cli.envs.rooms.predicates import REGISTRY
    from dirl_cli.envs.rooms.sim import RoomsSim

    envdef = RoomsEnvDef(grid=(2, 2))
    sim = RoomsSim(envdef)
    return EdgeTask(
        sim=sim,
        start_states=sim.initial_states(200, rng),
        target=REGISTRY.get("reach").bind((1, 0), envdef),
        safe_first=lambda obs: np.full(len(obs), np.inf),
        safe_second=None,
        horizon=20,
        needs_step=False,
    )


def rate(module, episodes: int, seed: int, cpu: bool, **cfg) -> tuple[float, float]:
    """(gradient steps/s during updates, success of the last 100 training episodes)."""
    import time
    import types

    clock = time.process_time if cpu else time.perf_counter
    module.time = types.SimpleNamespace(perf_counter=clock)  # the learner's only use of time
    rng = np.random.default_rng(seed)
    res = module.learn(edge(rng), module.TD3Config(**cfg), rng, episodes=episodes)
    last = res.log[-1]
    return last["gradient_steps"] / last["train_s"], last["success_rate"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="HEAD", help="git revision to compare against")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--episodes", type=int, default=150, help="training episodes per run")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--bf16", action="store_true", help="also time the tree with bf16=True")
    ap.add_argument("--wall", action="store_true", help="time with the wall clock, not CPU time")
    args = ap.parse_args()

    from dirl_cli.algos import td3 as current

    versions = {args.baseline: (load_revision(args.baseline), {}), "working tree": (current, {})}
    if args.bf16:
        versions["tree, bf16"] = (current, {"bf16": True})
    rates: dict[str, list[float]] = {name: [] for name in versions}
    for r in range(args.rounds):
        for name, (module, cfg) in versions.items():
            steps_s, success = rate(module, args.episodes, args.seed, not args.wall, **cfg)
            rates[name].append(steps_s)
            print(f"round {r}  {name:14s} {steps_s:7.1f} gradient steps/{'s' if args.wall else 'CPU s'}  "
                  f"(training success, last 100 episodes: {success:.2f})", flush=True)  # fmt: skip
    base = statistics.median(rates[args.baseline])
    for name, xs in rates.items():
        med = statistics.median(xs)
        print(f"{name:14s} median {med:7.1f} gradient steps/s  ({med / base:.2f} x baseline)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
