"""Whole-process CPU per env step of rooms tasks, and where it goes (docs/benchmarks.md,
"Rooms: CPU per env step").

    nice -n 10 python benchmarks/rooms_cpu.py                       # the two tasks, 5 runs
    nice -n 10 python benchmarks/rooms_cpu.py --base BASE     # ... and a ratio to a tree
    nice -n 10 python benchmarks/rooms_cpu.py TASK.yaml --runs 3 --no-parts
    nice -n 10 python benchmarks/rooms_cpu.py --base BASE --learn-loop --runs 3

Each run is a fresh ``python -m dirl_cli train TASK --no-store -q --seed 0`` with
``OMP_NUM_THREADS=1`` and dirl's bytecode cached, as an installed package has it (a
folder of this invocation, written by one uncounted run per tree; ``--no-bytecode`` keeps
the environment's PYTHONDONTWRITEBYTECODE, and every run compiles dirl's modules). Its CPU
is the child's user + sys time (``os.wait4``), divided by the run's env steps
(manifest.json). With ``--base`` the two trees' runs alternate (the breakdown's timed runs
too), so a load on the shared machine falls on both alike; the ratio is of the two medians.

The breakdown (``--parts``, the default) is a second set of runs of the same command in
one process with process-time timers around the main functions, each part's time
exclusive of the parts it calls: simulator (``RoomsSim.step``), edge env
(``EdgeVecEnv.step`` and ``reset`` without the simulator), policy (the batched forward
pass in ARS's rollouts and ``MLPPolicy.act``), ARS (``learn`` without its rollouts:
noise, update, statistics, checks' bookkeeping), estimates (``methods.edges.estimate``
without its rollouts), route fields (``route._route_steps``: the grid searches), task load
(``task.config.load_task``), spec grammar (the parser's lark tables), region checks (the
pre-flight ``dirl train`` check of every subgoal), writing the run (the run directory's
files: JSON, tensors, arrays, logs), imports (module loading) and the rest (the command
line, the search, the final evaluation's own work). "interpreter" is the child's CPU
before the timers start (the interpreter, site, this script's start): its whole-process
CPU minus the timed total. "estimates, all in" and "final evaluation, all in" are those
two phases with their rollouts; "before training" is the whole process's CPU when the
first ARS ``learn`` starts (its start-up, interpreter included).

``--learn-loop`` times the ARS learn loop alone: a child runs the task keeping every
``learn`` call (task, settings, budget, a copy of its generator), replays them all three
times and reports the best, with a digest of the weights and logs; the trees' digests
must agree. The timers add a little to every part; the total of these
runs is printed beside them.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TASKS = ["dirl_cli/data/specs/rooms16-blocked/phi5.yaml", "dirl_cli/data/specs/rooms9/phi5.yaml"]
PARTS = [
    "simulator", "edge env", "policy", "ARS", "estimates", "route fields", "task load",
    "spec grammar", "region checks", "writing the run", "imports", "rest",
]  # fmt: skip
WHOLE = ["estimates, all in", "final evaluation, all in"]  # phases, their rollouts included


def env_steps(run_dir: Path) -> int:
    return int(json.loads((run_dir / "manifest.json").read_text())["total_env_steps"])


def child_env(tree: Path, pycache: Path | None) -> dict[str, str]:
    env = dict(os.environ, PYTHONPATH=str(tree), OMP_NUM_THREADS="1")
    env.pop("DIRL_STORE", None)
    if pycache is not None:  # bytecode cached as an installed package has it
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = str(pycache / tree.as_posix().strip("/").replace("/", "+"))
    return env


def timed_run(tree: Path, task: Path, parts: bool, pycache: Path | None) -> dict:
    """One fresh process: its CPU seconds, env steps, and (``parts``) the breakdown."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        args = ["train", str(task), "--out", str(out), "--no-store", "-q", "--seed", "0"]
        if parts:
            cmd = [sys.executable, __file__, "--child", str(Path(tmp) / "parts.json"), *args]
        else:
            cmd = [sys.executable, "-m", "dirl_cli", *args]
        env = child_env(tree, pycache)
        proc = subprocess.Popen(cmd, env=env, cwd=tmp, stdout=subprocess.DEVNULL)
        _, status, usage = os.wait4(proc.pid, 0)
        if os.waitstatus_to_exitcode(status) != 0:
            sys.exit(f"rooms_cpu.py: {' '.join(cmd)} failed (tree {tree})")
        row = {"cpu": usage.ru_utime + usage.ru_stime, "steps": env_steps(out)}
        if parts:
            row["parts"] = json.loads((Path(tmp) / "parts.json").read_text())
            # before the timers start: the interpreter, site and this script's own start
            row["parts"]["interpreter"] = row["cpu"] - row["parts"]["total"]
        return row


# ------------------------------------------------------------------ the timed child


def child(out: str, argv: list[str]) -> None:
    """Run ``dirl`` with ``argv`` in this process, timers on; write the parts to ``out``."""
    import importlib._bootstrap as boot
    import resource
    import time

    clock = time.process_time
    spent = dict.fromkeys(PARTS, 0.0)
    stack: list[list] = []  # [part, start, time spent in nested parts]

    def enter(part: str) -> None:
        stack.append([part, clock(), 0.0])

    def leave() -> None:
        part, start, inner = stack.pop()
        total = clock() - start
        spent[part] += total - inner
        if stack:
            stack[-1][2] += total

    def wrap(fn, part: str):
        def timed(*a, **k):
            enter(part)
            try:
                return fn(*a, **k)
            finally:
                leave()

        return timed

    def whole(fn, name: str):  # the inclusive time of a phase, beside the parts
        def timed(*a, **k):
            start = clock()
            try:
                return fn(*a, **k)
            finally:
                spent[name] = spent.get(name, 0.0) + clock() - start

        return timed

    boot._find_and_load = wrap(boot._find_and_load, "imports")
    t0 = clock()
    import dirl_cli.run.checkpoint as ck  # first: its writers are wrapped before use

    for name in ("write_json", "atomic_write_text", "save_tensors", "save_array"):
        setattr(ck, name, wrap(getattr(ck, name), "writing the run"))
    import dirl_cli.algos.ars as ars
    import dirl_cli.algos.nets as nets
    import dirl_cli.envs.edge as edge
    import dirl_cli.envs.rooms.route as route
    import dirl_cli.envs.rooms.sim as sim
    import dirl_cli.methods.edges as edges

    sim.RoomsSim.step = wrap(sim.RoomsSim.step, "simulator")
    edge.EdgeVecEnv.step = wrap(edge.EdgeVecEnv.step, "edge env")
    edge.EdgeVecEnv.reset = wrap(edge.EdgeVecEnv.reset, "edge env")
    ars._rollout_stacked = wrap(ars._rollout_stacked, "policy")
    nets.MLPPolicy.act = wrap(nets.MLPPolicy.act, "policy")
    ars.learn = wrap(ars.learn, "ARS")
    plain_learn = ars.learn

    def first_learn(*a, **k):  # the whole process's CPU when training starts
        usage = resource.getrusage(resource.RUSAGE_SELF)
        spent["before training"] = usage.ru_utime + usage.ru_stime
        ars.learn = plain_learn
        return plain_learn(*a, **k)

    ars.learn = first_learn
    edges.estimate = wrap(edges.estimate, "estimates")
    route._route_steps = wrap(route._route_steps, "route fields")
    edges.estimate = whole(edges.estimate, "estimates, all in")
    import dirl_cli.cli.train as cli_train
    import dirl_cli.spec.parser as parser
    import dirl_cli.task.config as config

    config.load_task = wrap(config.load_task, "task load")
    parser._lark = wrap(parser._lark, "spec grammar")
    cli_train._check_regions = wrap(cli_train._check_regions, "region checks")
    import dirl_cli.task.rollouts as rollouts

    rollouts.judged = whole(rollouts.judged, "final evaluation, all in")
    from dirl_cli.cli import app

    try:
        app(argv)
    except SystemExit as e:
        if e.code not in (0, None):
            raise
    total = clock() - t0
    spent["rest"] = total - sum(spent[p] for p in PARTS)
    spent["total"] = total
    Path(out).write_text(json.dumps(spent))


def learn_child(out: str, argv: list[str]) -> None:
    """Run ``dirl`` with ``argv``, keeping every ARS ``learn`` call (its task, settings,
    budget and a copy of its generator), then replay them all 3 times: write the env steps,
    the best CPU of the 3 and a digest of the results (weights and logs) to ``out``."""
    import copy
    import hashlib
    import time

    import numpy as np

    import dirl_cli.algos.ars as ars

    calls, learn = [], ars.learn

    def keep(task, cfg, rng, *a, **k):
        calls.append((task, cfg, copy.deepcopy(rng), a, k))
        return learn(task, cfg, rng, *a, **k)

    ars.learn = keep
    from dirl_cli.cli import app

    try:
        app(argv)
    except SystemExit as e:
        if e.code not in (0, None):
            raise
    digest, times = hashlib.sha256(), []
    for rep in range(3):
        cpu = steps = 0
        for task, cfg, rng, a, k in calls:
            start = time.process_time()
            res = learn(task, cfg, copy.deepcopy(rng), *a, **k)
            cpu += time.process_time() - start
            steps += res.env_steps
            if rep == 0:
                for w in [*res.policy.weights, *res.policy.biases]:
                    digest.update(np.ascontiguousarray(w).tobytes())
                digest.update(json.dumps(res.log).encode())
        times.append(cpu)
    Path(out).write_text(
        json.dumps({"steps": steps, "cpu": min(times), "digest": digest.hexdigest()})
    )


def learn_loop(task: Path, trees: dict[str, Path], runs: int, pycache: Path | None) -> None:
    """The ARS learn loop alone: us per env step (best of 3 replays, median over ``runs``
    processes per tree, the trees alternating) and whether the results are the same."""
    rows: dict[str, list[dict]] = {name: [] for name in trees}
    for _ in range(runs):
        for name, tree in trees.items():
            with tempfile.TemporaryDirectory() as tmp:
                args = ["train", str(task), "--out", f"{tmp}/run", "--no-store", "-q"]
                cmd = [sys.executable, __file__, "--learn-child", f"{tmp}/loop.json", *args]
                cmd += ["--seed", "0"]
                subprocess.run(cmd, env=child_env(tree, pycache), cwd=tmp, check=True,
                               stdout=subprocess.DEVNULL)  # fmt: skip
                rows[name].append(json.loads(Path(f"{tmp}/loop.json").read_text()))
    print(f"{task.relative_to(ROOT) if task.is_relative_to(ROOT) else task} (learn loop):")
    med = {}
    for name, rs in rows.items():
        med[name] = statistics.median(r["cpu"] for r in rs)
        print(f"  {name}: {rs[0]['steps']:,} env steps, {us(med[name], rs[0]['steps'])} us/step "
              f"(median of {len(rs)}, each the best of 3 replays)")  # fmt: skip
    digests = {r["digest"] for rs in rows.values() for r in rs}
    print(
        f"  results: {'the same' if len(digests) == 1 else 'DIFFERENT'} ({len(digests)} digest(s))"
    )
    if "base" in med:
        print(f"  ratio this / base: {med['this'] / med['base']:.3f}")


# ------------------------------------------------------------------ report


def us(x: float, steps: int) -> str:
    return f"{1e6 * x / steps:.2f}"


def main() -> None:
    if len(sys.argv) > 2 and sys.argv[1] == "--child":
        child(sys.argv[2], sys.argv[3:])
        return
    if len(sys.argv) > 2 and sys.argv[1] == "--learn-child":
        learn_child(sys.argv[2], sys.argv[3:])
        return
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("tasks", nargs="*", type=Path, default=[ROOT / t for t in TASKS])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--base", type=Path, help="a second code tree, run alternately")
    ap.add_argument("--no-parts", dest="parts", action="store_false")
    ap.add_argument(
        "--learn-loop",
        action="store_true",
        help="time the ARS learn loop alone (every learn call of the run, replayed)",
    )
    ap.add_argument(
        "--no-bytecode",
        dest="bytecode",
        action="store_false",
        help="keep the environment's PYTHONDONTWRITEBYTECODE: every run compiles dirl's modules",
    )
    args = ap.parse_args()
    trees = {"this": ROOT} | ({"base": args.base.resolve()} if args.base else {})
    with tempfile.TemporaryDirectory() as cache:
        pycache = Path(cache) if args.bytecode else None
        for tree in trees.values():  # a first run writes the bytecode; not counted
            timed_run(tree, ROOT / TASKS[1], False, pycache)
        for task in args.tasks:
            if args.learn_loop:
                learn_loop(task.resolve(), trees, args.runs, pycache)
            else:
                report(task.resolve(), trees, args, pycache)


def report(task: Path, trees: dict[str, Path], args, pycache: Path | None) -> None:
    """Print one task's medians, the ratio and (``args.parts``) the breakdown."""
    rows: dict[str, list[dict]] = {name: [] for name in trees}
    for _ in range(args.runs):
        for name, tree in trees.items():
            rows[name].append(timed_run(tree, task, False, pycache))
    print(f"{task.relative_to(ROOT) if task.is_relative_to(ROOT) else task}:")
    med = {}
    for name, rs in rows.items():
        steps = rs[0]["steps"]
        if any(r["steps"] != steps for r in rs):
            sys.exit(f"rooms_cpu.py: tree {name} gave different env steps across runs")
        med[name] = statistics.median(r["cpu"] for r in rs)
        each = ", ".join(us(r["cpu"], steps) for r in rs)
        print(f"  {name} ({trees[name]}): {steps:,} env steps, {med[name]:.3f} s CPU, "
              f"{us(med[name], steps)} us/step median of {len(rs)} ({each})")  # fmt: skip
    if "base" in med:
        print(f"  ratio this / base: {med['this'] / med['base']:.3f}")
    if not args.parts:
        return
    parts: dict[str, list[dict]] = {name: [] for name in trees}
    for _ in range(args.runs):  # the trees alternate here too
        for name, tree in trees.items():
            parts[name].append(timed_run(tree, task, True, pycache))
    for name, prs in parts.items():
        steps = prs[0]["steps"]
        cells = []
        for part in ["interpreter", *PARTS, "total", *WHOLE, "before training"]:
            v = statistics.median(r["parts"].get(part, 0.0) for r in prs)
            cells.append(f"{part} {us(v, steps)}")
        print(f"  {name} parts, us/step (median of {len(prs)}, timers on): " + ", ".join(cells))


if __name__ == "__main__":
    main()
