"""What an HRM run's final controller chooses at the machine's initial state: the fraction
of its greedy choices of each option from fresh start states of the task's environment.

    python benchmarks/hrm_choices.py benchmarks/out/rm_methods/rooms9-phi5-hrm-s0 --states 1000

One JSON line per run: the controller kind, how many start states left the machine in its
initial state after the first observation, and the share of each option chosen there
the controller's mean value of each there, and where greedy rollouts of the final policy
left the initial state (the state entered and its room) (a tabular controller chooses the same
option everywhere; a DQN's choice may depend on where the rollout starts).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dirl_cli.algos.hrm_dqn import q_values
from dirl_cli.lifecycle.evaluate import load_run
from dirl_cli.methods.hrm import TableChooser
from dirl_cli.task.rollouts import rollout


def left_q0(run, n: int, seed: int) -> dict:
    """Where ``n`` greedy rollouts of the task's eval horizon left the initial state: the
    state entered and, in a rooms env, the room (row, col) of that first step."""
    bound, policy = run.bound, run.policy
    obs, _, _ = rollout(bound, policy, n, bound.task.eval.horizon, np.random.default_rng(seed))
    st, env = policy.stepper, bound.task.env
    pitch = getattr(env, "room_size", None)
    pitch = None if pitch is None else pitch + env.wall
    u, out = st.reset(obs[:, 0]), ["never"] * n
    for i in np.flatnonzero(u != st.machine.initial):
        out[i] = f"q{u[i]} at the start"
    for t in range(1, obs.shape[1]):
        at = u == st.machine.initial
        if not at.any():
            break
        rows = np.flatnonzero(at)
        v = st.step(u[rows], obs[rows, t])[0]
        for i, w in zip(rows, v, strict=True):
            if w != st.machine.initial:
                room = (
                    ""
                    if pitch is None
                    else f" in room {tuple(int(c) for c in obs[i, t, :2] // pitch)}"
                )
                out[i] = f"q{w}{room}"
        u[rows] = v
    keys, counts = np.unique(out, return_counts=True)
    return {k: round(int(c) / n, 4) for k, c in zip(keys, counts, strict=True)}


def choices(run_dir: Path, n: int, seed: int, rollouts: int) -> dict:
    run = load_run(run_dir)
    try:
        policy, sim = run.policy, run.bound.sim
        if run.record.method != "hrm":
            raise SystemExit(f"{run_dir}: an {run.record.method} run, not an HRM one")
        obs = sim.reset(sim.initial_states(n, np.random.default_rng(seed)))
        policy.reset(obs)
        q0 = policy.stepper.machine.initial
        at = policy.u == q0
        picked = policy.o[at]
        share = {
            f"q{a}->q{b}": round(float(np.mean(picked == i)), 4)
            for i, (a, b) in enumerate(policy.options)
            if a == q0
        }
        ch, u = policy.choose, policy.u[at]
        if isinstance(ch, TableChooser):
            q = ch.q[u]
        else:
            q = q_values(ch.layers, obs[at].astype(np.float32), u, ch.n_states)
        mean_q = {
            f"q{a}->q{b}": round(float(q[:, i].mean()), 2)
            for i, (a, b) in enumerate(policy.options)
            if a == q0
        }
        ctl = run.record.method_data.get("controller", "tabular")
        return {"run": str(run_dir), "controller": ctl, "states": n, "at_q0": int(at.sum()),
                "share_at_q0": share, "mean_q_at_q0": mean_q,
                "left_q0": left_q0(run, rollouts, seed)}  # fmt: skip
    finally:
        run.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--states", type=int, default=1000, help="fresh start states per run")
    ap.add_argument("--rollouts", type=int, default=200, help="greedy rollouts per run")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    for r in args.runs:
        print(json.dumps(choices(r, args.states, args.seed, args.rollouts)))


if __name__ == "__main__":
    main()
