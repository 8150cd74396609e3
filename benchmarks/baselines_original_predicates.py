"""Ablation: SPECTRL / TLTL trained on the original code's rooms predicate values.

The house's ``reach`` is the L-inf margin inside the box and minus the L1 distance outside
(dirl_cli/envs/rooms/predicates.py); the original's is the L-inf margin everywhere (minus the
L-inf distance outside). Both are positive exactly inside the open box, so success (judged
with the house's predicates) means the same; only the training reward differs.

    python benchmarks/baselines_original_predicates.py specs/rooms9/phi5.yaml spectrl 0 OUT
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from dirl_cli.envs.rooms.predicates import CentreBoxValue
from dirl_cli.lifecycle.train import bind_task
from dirl_cli.task.config import load_task


class LinfBoxValue:
    """sign * min(m_0, m_1): the original's margin, inside and outside the box."""

    def __init__(self, box: CentreBoxValue):
        self.box = box

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        b = self.box
        s0, s1 = obs[..., 0], obs[..., 1]
        m0 = np.minimum(s0 - b.low[0], b.high[0] - s0)
        m1 = np.minimum(s1 - b.low[1], b.high[1] - s1)
        return b.sign * np.minimum(m0, m1)


def main(task_path: str, method: str, seed: str, out: str) -> None:
    """Train ``method`` (spectrl or tltl, the registry's method with its default settings)
    with the L-inf values in its training reward only, in run directory ``out``; success
    on the curve (and at the end, 1000 fresh rollouts) is judged with the house's
    predicates. The run directory is a normal one, but ``dirl eval`` on it would feed the
    house's values to SPECTRL's registers, so the final evaluation is done here."""
    from dirl_cli.algos.rollout_ars import judge, run_policy
    from dirl_cli.core.registry import method as get_method
    from dirl_cli.lifecycle.train import env_yaml, new_manifest, override, resolved_task_yaml
    from dirl_cli.methods.base import TrainContext
    from dirl_cli.run.callbacks import CallbackList, RunSaver

    task = override(load_task(task_path), seed=int(seed), method=method)
    bound = bind_task(task)
    linf = {
        a: LinfBoxValue(f) if isinstance(f, CentreBoxValue) else f for a, f in bound.fns.items()
    }
    base = get_method(method)

    class Ablation(type(base)):
        def product_task(self, cfg, b, horizon):
            t = super().product_task(cfg, b, horizon)
            return type(t)(
                **{
                    **{k: getattr(t, k) for k in ("spec", "sim", "horizon")},
                    "fns": linf,
                    **(
                        {"bound": t.bound, "min_reward": t.min_reward}
                        if method == "spectrl"
                        else {}
                    ),
                }
            )

    run_dir = Path(out)
    run_dir.mkdir(parents=True, exist_ok=True)
    saver = RunSaver(run_dir)
    saver.write_task(resolved_task_yaml(task), env_yaml(task))
    m = new_manifest(task, bound.graph)
    abl = Ablation()
    m = abl.train(TrainContext(bound, run_dir, m, CallbackList([saver])))
    policy = abl.load_policy(run_dir, m, bound)
    traj, _ = run_policy(policy, 1000, policy.task.horizon, np.random.default_rng([int(seed), 7]))
    ok = judge(task.spec, bound.fns, traj)
    print(
        {
            "method": method,
            "seed": int(seed),
            "env_steps": m.total_env_steps,
            "final": float(ok.mean()),
        }
    )


if __name__ == "__main__":
    main(*sys.argv[1:5])
