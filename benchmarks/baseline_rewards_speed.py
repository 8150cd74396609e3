"""Time the baselines' rollout scores on 9-rooms phi5: TLTL robustness of a batch of
rollouts, and SPECTRL's monitor (one step of the batch, and a whole rollout's H + 1 steps).

    python benchmarks/baseline_rewards_speed.py [--rollouts 60] [--steps 70]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from dirl_cli.lifecycle.train import bind_task
from dirl_cli.methods.spectrl_monitor import ShapedReward, TaskMonitor
from dirl_cli.methods.tltl_robustness import trajectory_robustness
from dirl_cli.task.config import load_task

ROOT = Path(__file__).resolve().parents[1]


def best_of(fn, repeats: int) -> float:
    """Median seconds of ``repeats`` calls."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rollouts", type=int, default=60)
    ap.add_argument("--steps", type=int, default=70)
    ap.add_argument("--repeats", type=int, default=30)
    a = ap.parse_args()
    bound = bind_task(load_task(ROOT / "specs/rooms9/phi5.yaml"))
    spec = bound.task.spec
    rng = np.random.default_rng(0)
    traj = rng.uniform(0, 28, size=(a.rollouts, a.steps + 1, 2))
    t = best_of(lambda: trajectory_robustness(spec, bound.pred_fn, traj), a.repeats)
    print(f"TLTL robustness, {a.rollouts} rollouts x {a.steps} steps: {t * 1e3:.2f} ms")
    mon = TaskMonitor(spec, 9.0)
    fns = {p: bound.pred_fn(p) for p in mon.preds}

    def whole():
        shaped = ShapedReward(mon, a.rollouts)
        for k in range(a.steps + 1):
            pv = mon.pred_values(fns.__getitem__, traj[:, k])
            shaped.observe(pv, rng.normal(size=(a.rollouts, mon.max_out)))
        return shaped.reward()

    t = best_of(whole, max(3, a.repeats // 5))
    print(
        f"SPECTRL monitor ({mon.n_states} states, {mon.n_regs} registers, {len(mon.edges)} edges),"
        f" {a.rollouts} rollouts x {a.steps + 1} states: {t * 1e3:.2f} ms"
        f" ({t * 1e6 / (a.steps + 1):.0f} us per step)"
    )


if __name__ == "__main__":
    main()
