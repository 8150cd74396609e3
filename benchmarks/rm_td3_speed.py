"""Gradient steps per second of the reward-machine methods' TD3Agent: this tree against a git
revision (the torch agent before the numpy one: ``--baseline fae1aed``), interleaved.

Each round fills both agents' buffers with the same random product experience (5 features +
a one-hot of ``--onehot`` machine states, 2-d actions), then times ``train(--steps)`` of the
baseline and of this tree's agent one after the other, so both see the same load on the
shared machine. The clock is the process's CPU time (torch on one thread, as run_product
set it); the numbers printed are gradient steps per CPU second, and ``act`` on one
observation in microseconds. Sizes: QRM's (hidden 30 x 30, batch 100) and, with
``--copies 3``, CRM's batch of 300.

    python benchmarks/rm_td3_speed.py --baseline fae1aed --rounds 5 --steps 1000 --copies 1 3
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dirl_cli.algos.td3 import TD3Config  # noqa: E402
from dirl_cli.algos.td3_agent import TD3Agent  # noqa: E402


def load_revision(rev: str):
    """``dirl_cli.algos.td3_agent`` as it is at git revision ``rev``, as a separate module."""
    for where in ("algos", "methods"):  # methods/ before the learners moved to algos/
        got = subprocess.run(
            ["git", "-C", str(ROOT), "show", f"{rev}:dirl_cli/{where}/td3_agent.py"],
            capture_output=True, text=True,
        )  # fmt: skip
        if got.returncode == 0:
            break
    got.check_returncode()
    text = got.stdout
    path = Path(tempfile.mkdtemp()) / "td3_agent_baseline.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location("td3_agent_baseline", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def make(cls, copies: int, onehot: int, seed: int):
    cfg = TD3Config(hidden=(30, 30), batch_size=100 * copies, buffer_size=200_000 * copies)
    low, high = -np.ones(2), np.ones(2)
    agent = cls(5 + onehot, 2, low, high, cfg, np.random.default_rng(seed), 5)
    r = np.random.default_rng(seed + 1)
    n = 20_000
    obs = np.concatenate([r.uniform(0, 9, (n, 5)), np.eye(onehot)[r.integers(0, onehot, n)]], 1)
    agent.add(obs, r.uniform(-1, 1, (n, 2)), r.random(n) < 0.01, obs, r.random(n) < 0.01)
    agent.train(10)  # fits the normaliser, warms caches
    return agent


def timed(fn, n: int) -> float:
    t0 = time.process_time()
    fn(n)
    return time.process_time() - t0


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--baseline", default="fae1aed")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--copies", type=int, nargs="+", default=[1, 3])
    p.add_argument("--onehot", type=int, default=4)
    args = p.parse_args()
    import torch

    torch.set_num_threads(1)
    old = load_revision(args.baseline).TD3Agent
    for copies in args.copies:
        a_old, a_new = make(old, copies, args.onehot, 0), make(TD3Agent, copies, args.onehot, 0)
        one = a_new.rb.data[:1, : 5 + args.onehot].astype(np.float64)
        rates: dict[str, list[float]] = {"torch": [], "numpy": []}
        acts: dict[str, list[float]] = {"torch": [], "numpy": []}
        for _ in range(args.rounds):
            for name, agent in (("torch", a_old), ("numpy", a_new)):
                rates[name].append(args.steps / timed(agent.train, args.steps))
                k = 2000
                acts[name].append(
                    1e6 * timed(lambda n, a=agent, o=one: [a.act(o) for _ in range(n)], k) / k
                )
        med = {k: statistics.median(v) for k, v in rates.items()}
        print(
            f"batch {100 * copies}: torch {med['torch']:.0f} steps/s, numpy {med['numpy']:.0f} "
            f"steps/s, {med['numpy'] / med['torch']:.2f}x (median of {args.rounds} rounds of "
            f"{args.steps}); act: torch {statistics.median(acts['torch']):.0f} us, numpy "
            f"{statistics.median(acts['numpy']):.0f} us"
        )


if __name__ == "__main__":
    main()
