"""Where the final policies of reward-machine runs end: in the machine's terminal state, in
its sink, or in neither, on 500 rollouts of horizon 150 from the start distribution, with
their success judged by the spec's monitor (as `dirl eval`).

    python benchmarks/machine_ends.py RUN_DIR [RUN_DIR ...]

docs/benchmarks.md ("The reward machines' violation penalty") used it on 9-rooms phi4.
"""

import sys

import numpy as np

from dirl_cli.lifecycle.evaluate import load_run
from dirl_cli.rm import compile_machine
from dirl_cli.rm.step import MachineStepper
from dirl_cli.task.rollouts import judge, rollout


def main(run_dirs: list[str], n: int = 500, horizon: int = 150) -> None:
    for d in run_dirs:
        run = load_run(d)
        b = run.bound
        m = compile_machine(b.task.spec)
        st = MachineStepper(m, b.fns)
        traj, _, lengths = rollout(b, run.policy, n, horizon, np.random.default_rng(7))
        u = st.reset(traj[:, 0])
        for t in range(1, traj.shape[1]):
            live = ~st.done(u)
            nxt = u.copy()
            nxt[live] = st.step(u[live], traj[live, t])[0]
            u = nxt
        ok = judge(b, traj, lengths)
        sink, term = int((u == m.sink).sum()), int((u == m.terminal).sum())
        print(
            f"{d}: success {ok.mean():.3f}; machine ends: terminal {term}, sink {sink}, "
            f"neither {n - sink - term} (of {n})"
        )


if __name__ == "__main__":
    main(sys.argv[1:])
