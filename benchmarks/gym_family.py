"""A seeded family of tasks on third-party gymnasium worlds, each with defaults only (issue 27).

    python benchmarks/gym_family.py --seed 0 --out OUT/family            # write the tasks
    nice -n 10 python benchmarks/gym_family.py --seed 0 --out OUT/family --run --seeds 0-2 \\
        > OUT/family.jsonl                                                # train and judge each
    python benchmarks/gym_family.py --table OUT/family.jsonl             # the markdown table
    python benchmarks/gym_family.py --by-task OUT/family.jsonl           # a row per task

Worlds (env files written next to the tasks, as a user would write them: YAML only):

* ``umaze``, ``medium``: gymnasium-robotics' PointMaze U-maze and Medium, the ball starting
  in a corner cell, ``at(cx, cy)`` within 0.4 of a point, the maze's walls from its own
  ``maze_map``. Tasks: one to three ``at`` targets at free cell centres, each a new cell,
  in every direction from the one before;
* ``acrobot``: gymnasium's Acrobot-v1 (Discrete), the elbow's height ``-cos(theta1)`` and the
  tip's as derived coordinates. Tasks: the elbow above a random height, then (half of
  them) down below another and slow, or the tip above a random height;
* ``mountaincar``: gymnasium's MountainCar-v0 (Discrete), ``left_of(p)``/``right_of(p)``
  half-spaces. Tasks: two to four swings alternating left and right, each further out
  (not filtered; ``--witness`` shows that a hand-written controller does each of the
  ``--seed 0`` family from 20 start states, each leg within 200 steps, never ending the
  episode at the flag before the last leg);
* ``reacher``, ``pendulum``, ``mcc``: worlds with continuous actions, drawn after the others
  (so the tasks above are the same): gymnasium's Reacher-v5 (``near(r)`` and ``far(r)`` over
  the fingertip-to-target vector, ``slow(v)`` over the joint velocities; tasks: near, near and
  slow, or to the target, away and back), Pendulum-v1 (``up``/``down`` over cos(theta),
  ``left``/``right`` over sin(theta), ``slow``; tasks: up and slow, a side first, or down
  after) and MountainCarContinuous-v0 (the ``mountaincar`` atoms; one to three swings, then
  the flag at 0.45, where that env ends an episode);
* ``cartpole``: gymnasium's CartPole-v1 (Discrete), ``right_of(p)``/``left_of(p)`` over the
  cart's position and ``upright(a)`` over the pole's angle (the env file of
  ``benchmarks/issue27/envs/cartpole.yaml``). Tasks: one to three legs, alternately right of
  and left of a random distance (0.3 to 1.0) from the centre, first side random, each
  ``ensuring upright(a)`` at one random tightness ``a`` (0.08 to 0.15; the env itself ends
  an episode at 0.21). A task is kept only if a hand-written controller (below) does it from
  20 of CartPole's own start states, each leg within 200 steps (the time scale dirl gives an
  edge) and the whole within 500 (CartPole-v1's episode); otherwise it is drawn again.

Every task file says only ``env:``, ``spec:`` and a ``description:`` (no ``train:``
section: the kind's defaults and the world's time scale). ``--run`` trains each task at each
seed with ``dirl train --no-store`` in this process's interpreter, one after the other, and
prints one JSON row per run (the judged success on the task's 1000 fresh rollouts, its CI,
env steps, CPU seconds, and each edge's status, estimate, stop reason and env steps from the
run's manifest), flushed as it goes; ``--keep DIR`` keeps the run directories of runs below
0.95 (or that failed) as ``DIR/TASK-sSEED`` for ``dirl eval``/``dirl report``.
"""

from __future__ import annotations

import argparse
import json
import random
import re
import resource
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]

MAZES = {
    "umaze": (
        "PointMaze_UMaze-v3",
        [[1, 1, 1, 1, 1], [1, 0, 0, 0, 1], [1, 1, 1, 0, 1], [1, 0, 0, 0, 1], [1, 1, 1, 1, 1]],
        [3, 1],
    ),
    "medium": (
        "PointMaze_Medium-v3",
        [
            [1, 1, 1, 1, 1, 1, 1, 1],
            [1, 0, 0, 1, 1, 0, 0, 1],
            [1, 0, 0, 1, 0, 0, 0, 1],
            [1, 1, 0, 0, 0, 1, 1, 1],
            [1, 0, 0, 1, 0, 0, 0, 1],
            [1, 0, 1, 0, 0, 1, 0, 1],
            [1, 0, 0, 0, 1, 0, 0, 1],
            [1, 1, 1, 1, 1, 1, 1, 1],
        ],
        [1, 1],
    ),
}
"""name -> (gymnasium-robotics id, its maze_map as registered, the start cell)."""


def worlds() -> dict[str, dict]:
    """The env definitions written next to the tasks."""
    out: dict[str, dict] = {}
    for name, (env_id, _, cell) in MAZES.items():
        out[name] = {
            "kind": "gymnasium",
            "env_id": f"gymnasium_robotics:{env_id}",
            "kwargs": {"continuing_task": True, "reset_target": False},
            "reset_options": {"reset_cell": cell},
            "observation": [{"key": "observation", "names": ["x", "y", "vx", "vy"]}],
            "atoms": {
                "at": {"params": ["cx", "cy"],
                       "ball": {"dims": ["x", "y"], "center": ["cx", "cy"], "radius": 0.4}}
            },
            "walls": {"dims": ["x", "y"], "maze": "env"},
            "plot": {"x": "x", "y": "y"},
        }  # fmt: skip
    out["acrobot"] = yaml.safe_load((ROOT / "benchmarks/issue27/envs/acrobot.yaml").read_text())
    out["mountaincar"] = {
        "kind": "gymnasium",
        "env_id": "MountainCar-v0",
        "state": "attributes",
        "state_attributes": ["state"],
        "observation": [{"names": ["x", "v"]}],
        "atoms": {
            "right_of": {"params": ["p"], "halfspace": {"dims": ["x"], "normal": [1], "offset": "p"}},
            "left_of": {"params": ["p"], "halfspace": {"dims": ["x"], "normal": [-1], "offset": "-p"}},
        },
    }  # fmt: skip
    out["cartpole"] = yaml.safe_load((ROOT / "benchmarks/issue27/envs/cartpole.yaml").read_text())
    near = {"ball": {"dims": ["dx", "dy"], "center": [0, 0], "radius": "r"}}
    out["reacher"] = {
        "kind": "gymnasium",
        "env_id": "Reacher-v5",
        "observation": [{"names": ["c1", "c2", "s1", "s2", "tx", "ty", "w1", "w2", "dx", "dy"]}],
        "atoms": {
            "near": {"params": ["r"], **near},
            "far": {"params": ["r"], "not": near},
            "slow": {"params": ["v"], "box": {"dims": ["w1", "w2"], "low": ["-v", "-v"], "high": ["v", "v"]}},
        },
    }  # fmt: skip
    out["pendulum"] = {
        "kind": "gymnasium",
        "env_id": "Pendulum-v1",
        "observation": [{"names": ["c", "s", "w"]}],
        "atoms": {
            "up": {"params": ["p"], "halfspace": {"dims": ["c"], "normal": [1], "offset": "p"}},
            "down": {"params": ["p"], "halfspace": {"dims": ["c"], "normal": [-1], "offset": "p"}},
            "left": {"params": ["p"], "halfspace": {"dims": ["s"], "normal": [1], "offset": "p"}},
            "right": {"params": ["p"], "halfspace": {"dims": ["s"], "normal": [-1], "offset": "p"}},
            "slow": {"params": ["v"], "box": {"dims": ["w"], "low": ["-v"], "high": ["v"]}},
        },
    }  # fmt: skip
    out["mcc"] = {**out["mountaincar"], "env_id": "MountainCarContinuous-v0"}
    return out


def _free_cells(name: str) -> tuple[list[tuple[float, float]], tuple[float, float]]:
    _, rows, (si, sj) = MAZES[name]
    h, w = len(rows), len(rows[0])

    def centre(i: int, j: int) -> tuple[float, float]:
        return (j + 0.5 - w / 2, h / 2 - i - 0.5)

    free = [centre(i, j) for i in range(h) for j in range(w) if rows[i][j] != 1]
    return free, centre(si, sj)


def _num(x: float) -> str:
    return str(int(x)) if x == int(x) else f"{x:g}"


def maze_task(name: str, rng: random.Random) -> tuple[str, str]:
    free, here = _free_cells(name)
    n = rng.randint(1, 3)
    picks = []
    for _ in range(n):
        options = [c for c in free if c != here]
        # every direction: a quadrant (dx, dy signs) first, then a cell in it where possible
        quads = sorted({(c[0] > here[0], c[1] > here[1]) for c in options})
        q = rng.choice(quads)
        here = rng.choice([c for c in options if (c[0] > here[0], c[1] > here[1]) == q])
        picks.append(here)
    spec = "; ".join(f"at({_num(x)}, {_num(y)})" for x, y in picks)
    return spec, f"{n} target(s) at free cell centres of the {name} maze"


def acrobot_task(rng: random.Random) -> tuple[str, str]:
    up = rng.choice([0.3, 0.5, 0.7])
    kind = rng.choice(["down", "tip", "up"])
    if kind == "down":
        low, slow = rng.choice([0.6, 0.8]), rng.choice([1.0, 1.5])
        return (
            f"elbow_above({up}); (elbow_below(-{low}) & slow({slow}))",
            "elbow up, then down and slow",
        )
    if kind == "tip":
        return f"elbow_above({up}); tip_above({rng.choice([0.5, 1.0])})", "elbow up, then the tip"
    return f"elbow_above({up})", "the elbow up"


def mountaincar_task(rng: random.Random) -> tuple[str, str]:
    n = rng.randint(2, 4)
    lefts = sorted(rng.sample([-0.6, -0.7, -0.8, -0.9, -1.0, -1.1], n), reverse=True)
    rights = sorted(rng.sample([-0.4, -0.3, -0.2, -0.1, 0.0, 0.2], n))
    parts = []
    for k in range(n):
        parts.append(f"left_of({lefts[k]})")
        parts.append(f"right_of({rights[k]})" if k < n - 1 else "right_of(0.5)")
    return "; ".join(parts), f"{n} swings, each further out, then the flag"


def _cartpole_gain() -> np.ndarray:
    """A discrete-time LQR gain for CartPole-v1 linearised about upright (gymnasium's
    constants: cart 1.0, pole 0.1, half length 0.5, tau 0.02), by Riccati iteration."""
    g, mc, mp, half, tau = 9.8, 1.0, 0.1, 0.5, 0.02
    m = mc + mp
    den = half * (4 / 3 - mp / m)
    a = np.zeros((4, 4))
    b = np.zeros((4, 1))
    a[0, 1] = a[2, 3] = 1.0
    a[3, 2], b[3, 0] = g / den, -1 / (m * den)
    a[1, 2], b[1, 0] = -mp * half * a[3, 2] / m, 1 / m - mp * half * b[3, 0] / m
    ad, bd = np.eye(4) + tau * a, tau * b
    q, r = np.diag([100.0, 10.0, 1000.0, 10.0]) * tau, np.array([[tau]])
    p = q.copy()
    for _ in range(5000):
        k = np.linalg.solve(r + bd.T @ p @ bd, bd.T @ p @ ad)
        p = q + ad.T @ p @ (ad - bd @ k)
    return k[0]


def _cartpole_rollout(legs, a, seed, gain, amax, wn, edge_steps=200):
    """Steps the hand-written controller takes on ``legs`` (each ``(+1, p)``: right of p,
    ``(-1, p)``: left of p) with the pole within ``a`` of upright all the way, from
    CartPole-v1's start state of ``seed``; None if it breaks ``a``, leaves the track or
    takes more than ``edge_steps`` on a leg. The controller: LQR (``gain``) about a reference
    that moves smoothly towards 0.15 beyond each leg's bound (acceleration at most ``amax``,
    a critically damped pull of natural frequency ``wn``), the pole's reference tilted by
    the reference's acceleration; push right where the LQR force is positive."""
    import gymnasium as gym

    env = gym.make("CartPole-v1").unwrapped
    s, _ = env.reset(seed=seed)
    t, xr, vr = 0, 0.0, 0.0
    for side, p in legs:
        goal, t0 = p + 0.15 * side, t
        while not side * (s[0] - p) >= 0:
            acc = float(np.clip(wn * wn * (goal - xr) - 2 * wn * vr, -amax, amax))
            vr += 0.02 * acc
            xr += 0.02 * vr
            err = np.array([s[0] - xr, s[1] - vr, s[2] - np.arctan(acc / 9.8), s[3]])
            s, *_ = env.step(1 if -gain @ err > 0 else 0)
            t += 1
            if abs(s[2]) > a or abs(s[0]) > 2.4 or t - t0 > edge_steps:
                return None
    return t


def cartpole_feasible(legs, a, starts: int = 20, episode: int = 500) -> bool:
    """Whether the controller of :func:`_cartpole_rollout`, at one of a few settings, does
    ``legs`` from each of ``starts`` start states within ``episode`` steps in all."""
    gain = _cartpole_gain()
    for amax in (0.3, 0.5, 0.8, 1.2):
        for wn in (2.0, 3.0):
            steps = []
            for seed in range(starts):
                t = _cartpole_rollout(legs, a, seed, gain, amax, wn)
                if t is None or t > episode:
                    break
                steps.append(t)
            if len(steps) == starts:
                return True
    return False


def cartpole_task(rng: random.Random) -> tuple[str, str]:
    while True:
        n = rng.randint(1, 3)
        side = rng.choice([1, -1])
        a = rng.choice([0.08, 0.1, 0.12, 0.15])
        legs = []
        for _ in range(n):
            legs.append((side, side * rng.choice([0.3, 0.5, 0.7, 1.0])))
            side = -side
        if cartpole_feasible(legs, a):
            break
    parts = [
        f"({'right_of' if side > 0 else 'left_of'}({_num(p)}) ensuring upright({a}))"
        for side, p in legs
    ]
    return "; ".join(parts), f"{n} leg(s) across the track, the pole within {a} rad of upright"


def mountaincar_feasible(legs, starts: int = 20, edge_steps: int = 200) -> bool:
    """Whether a hand-written controller does ``legs`` (``(+1, p)``: right of p, ``(-1, p)``:
    left of p) in MountainCar-v0 from each of ``starts`` start states, each leg within
    ``edge_steps``, the flag (x >= 0.5, where the env ends the episode) touched only by a
    last leg right of 0.5 or beyond. The controller pumps: full left while the car moves
    left (the left wall is harmless), full right while it moves right until its energy
    v^2/2 + 0.0025/3 sin(3x) reaches what the leg needs (0.0004 above the height of p) and
    stays 0.0003 below the flag's, nothing after."""
    import gymnasium as gym

    def height(x: float) -> float:
        return 0.0025 / 3 * np.sin(3 * x)

    env = gym.make("MountainCar-v0").unwrapped
    for seed in range(starts):
        env.reset(seed=seed)
        x, v = (float(z) for z in env.state)
        for side, p in legs:
            cap = 1.0 if p >= 0.5 else height(0.5) - 0.0003
            if side > 0 and p < 0.5:
                cap = min(cap, height(p) + 0.0004)
            for t in range(edge_steps + 1):
                if side * (x - p) >= 0:
                    break
                if t == edge_steps:
                    return False
                energy = v * v / 2 + height(x)
                action = 0 if v < 0 else (2 if energy < cap else 1)
                obs, _, terminated, _, _ = env.step(action)
                x, v = float(obs[0]), float(obs[1])
                if terminated and p < 0.5:
                    return False
    return True


def reacher_task(rng: random.Random) -> tuple[str, str]:
    r = rng.choice([0.02, 0.03, 0.05])
    kind = rng.choice(["near", "slow", "back"])
    if kind == "near":
        return f"near({r})", "the fingertip near the target"
    if kind == "slow":
        return f"(near({r}) & slow({rng.choice([1.0, 2.0])}))", "near the target, and slow"
    far = rng.choice([0.1, 0.15])
    return f"near(0.05); far({far}); near({r})", "to the target, away, and back"


def pendulum_task(rng: random.Random) -> tuple[str, str]:
    up, slow = rng.choice([0.9, 0.95]), rng.choice([0.5, 1.0, 1.5])
    top = f"(up({up}) & slow({slow}))"
    kind = rng.choice(["up", "side", "down"])
    if kind == "up":
        return top, "up and slow"
    if kind == "side":
        return (
            f"{rng.choice(['left', 'right'])}({rng.choice([0.5, 0.8])}); {top}",
            "a side, then up and slow",
        )
    return f"{top}; down({rng.choice([0.5, 0.9])})", "up and slow, then down"


def mcc_task(rng: random.Random) -> tuple[str, str]:
    n = rng.randint(1, 3)
    lefts = sorted(rng.sample([-0.6, -0.7, -0.8, -0.9, -1.0, -1.1], n), reverse=True)
    rights = sorted(rng.sample([-0.4, -0.3, -0.2, -0.1, 0.0], n))
    parts = []
    for k in range(n):
        parts.append(f"left_of({lefts[k]})")
        parts.append(f"right_of({rights[k]})" if k < n - 1 else "right_of(0.45)")
    return "; ".join(parts), f"{n} swings, each further out, then the flag"


def witness(spec: str) -> bool:
    """:func:`cartpole_feasible` or :func:`mountaincar_feasible` of a family task's spec."""
    legs = [(1 if name == "right_of" else -1, float(p))
            for name, p in re.findall(r"(right_of|left_of)\((-?[\d.]+)\)", spec)]  # fmt: skip
    tube = re.search(r"upright\(([\d.]+)\)", spec)
    return cartpole_feasible(legs, float(tube.group(1))) if tube else mountaincar_feasible(legs)


def family(seed: int, per_world: int) -> list[tuple[str, str, str, str]]:
    """(task name, world, spec, description) of the family drawn with ``seed``."""
    rng = random.Random(seed)
    out = []
    # cartpole last: the other worlds' tasks are those drawn before it was added
    # continuous worlds after them (issue 27's value-learner retry)
    draw = {"reacher": reacher_task, "pendulum": pendulum_task, "mcc": mcc_task}
    for world in ("umaze", "medium", "acrobot", "mountaincar", "cartpole", *draw):
        seen: set[str] = set()
        while len([t for t in out if t[1] == world]) < per_world:
            if world in MAZES:
                spec, why = maze_task(world, rng)
            elif world == "acrobot":
                spec, why = acrobot_task(rng)
            elif world == "cartpole":
                spec, why = cartpole_task(rng)
            elif world in draw:
                spec, why = draw[world](rng)
            else:
                spec, why = mountaincar_task(rng)
            if spec in seen:
                continue
            seen.add(spec)
            out.append((f"{world}-{len(seen):02d}", world, spec, why))
    return out


def write(out: Path, seed: int, per_world: int) -> list[Path]:
    (out / "envs").mkdir(parents=True, exist_ok=True)
    for name, body in worlds().items():
        (out / "envs" / f"{name}.yaml").write_text(yaml.safe_dump(body, sort_keys=False))
    files = []
    for name, world, spec, why in family(seed, per_world):
        f = out / f"{name}.yaml"
        f.write_text(
            yaml.safe_dump({"env": world, "spec": spec, "description": why}, sort_keys=False)
        )
        files.append(f)
    return files


def _edges(manifest: dict) -> dict:
    """Each edge's status, estimate, stop reason, env steps and retries from a run's manifest."""
    out = {}
    for key, e in manifest.get("edges", {}).items():
        out[key] = {k: e[k] for k in ("status", "estimate", "stop", "env_steps", "iterations")
                    if k in e}  # fmt: skip
        if e.get("retries"):
            out[key]["retries"] = len(e["retries"])
    return out


def run(files: list[Path], seeds: list[int], keep: Path | None = None) -> None:
    for f in files:
        for s in seeds:
            with tempfile.TemporaryDirectory() as tmp:
                before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_utime
                cmd = [sys.executable, "-m", "dirl_cli", "train", str(f), "--seed", str(s),
                       "--out", f"{tmp}/run", "--no-store", "--quiet"]  # fmt: skip
                proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
                cpu = resource.getrusage(resource.RUSAGE_CHILDREN).ru_utime - before
                row = {"task": f.stem, "spec": yaml.safe_load(f.read_text())["spec"], "seed": s,
                       "rc": proc.returncode, "cpu_s": round(cpu, 1)}  # fmt: skip
                curve = Path(tmp) / "run" / "curve.jsonl"
                if curve.exists() and curve.read_text().strip():
                    last = json.loads(curve.read_text().splitlines()[-1])
                    row.update(
                        success=last["success"], ci95=last["ci95"], env_steps=last["env_steps"]
                    )
                manifest = Path(tmp) / "run" / "manifest.json"
                if manifest.exists():
                    m = json.loads(manifest.read_text())
                    row.update(path=m.get("path"), edges=_edges(m))
                if proc.returncode != 0:
                    row["error"] = (proc.stderr.strip().splitlines() or [""])[-1][:300]
                if (
                    keep is not None
                    and row.get("success", 0.0) < 0.95
                    and (Path(tmp) / "run").exists()
                ):
                    shutil.copytree(Path(tmp) / "run", keep / f"{f.stem}-s{s}", dirs_exist_ok=True)
                print(json.dumps(row), flush=True)


def table(rows_file: Path) -> str:
    rows = [json.loads(x) for x in rows_file.read_text().splitlines() if x.strip()]
    lines = ["| task | spec | seed | judged success [95% CI] | env steps | CPU s |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        got = (f"{r['success']:.3f} [{r['ci95'][0]:.3f}, {r['ci95'][1]:.3f}]" if "success" in r
               else f"failed (exit {r['rc']})")  # fmt: skip
        steps = f"{r['env_steps']:,}" if "env_steps" in r else ""
        lines.append(
            f"| {r['task']} | `{r['spec']}` | {r['seed']} | {got} | {steps} | {r['cpu_s']} |"
        )
    return "\n".join(lines)


def _got(r: dict) -> str:
    if "success" not in r:
        return f"no result (exit {r['rc']})"
    return f"{r['success']:.3f} [{r['ci95'][0]:.3f}, {r['ci95'][1]:.3f}]"


def by_task(rows_files: list[Path]) -> str:
    """One row per task (its seeds side by side) over the rows of ``rows_files``, and the
    count of runs at or above 0.9 (and of seed-0 runs at or above 0.95)."""
    rows = [json.loads(x) for f in rows_files for x in f.read_text().splitlines() if x.strip()]
    seeds = sorted({r["seed"] for r in rows})
    tasks: dict[str, dict[int, dict]] = {}
    for r in rows:
        tasks.setdefault(r["task"], {})[r["seed"]] = r
    head = " | ".join(f"seed {s}" for s in seeds)
    lines = [
        f"| task | spec | {head} | env steps | CPU s |",
        "|---|---|" + "---|" * len(seeds) + "---|---|",
    ]
    for name, by_seed in tasks.items():
        spec = next(iter(by_seed.values()))["spec"]
        got = " | ".join(_got(by_seed[s]) if s in by_seed else "not run" for s in seeds)
        steps = " / ".join(
            f"{by_seed[s]['env_steps']:,}" if "env_steps" in by_seed.get(s, {}) else "-"
            for s in seeds
        )
        cpu = " / ".join(f"{by_seed[s]['cpu_s']:g}" if s in by_seed else "-" for s in seeds)
        lines.append(f"| {name} | `{spec}` | {got} | {steps} | {cpu} |")
    ok = sum(r.get("success", 0.0) >= 0.9 for r in rows)
    zero = [r for r in rows if r["seed"] == 0]
    ok0 = sum(r.get("success", 0.0) >= 0.95 for r in zero)
    lines.append("")
    lines.append(
        f"{ok} of {len(rows)} runs >= 0.9 ({len(tasks)} tasks); {ok0} of {len(zero)} seed-0 runs >= 0.95."
    )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0, help="the family's seed")
    ap.add_argument("--per-world", type=int, default=10)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--run", action="store_true", help="train every task at every --seeds")
    ap.add_argument("--seeds", default="0-2", help="training seeds: 0-2 or 0,3")
    ap.add_argument("--tasks", default="", help="only these task names (comma separated)")
    ap.add_argument("--worlds", default="", help="only these worlds' tasks (comma separated)")
    ap.add_argument(
        "--witness",
        action="store_true",
        help="print whether the hand-written controller does each CartPole and MountainCar task",
    )
    ap.add_argument("--keep", type=Path, help="keep the run directories of runs below 0.95 here")
    ap.add_argument("--table", type=Path, help="print the markdown table of a --run's rows")
    ap.add_argument(
        "--by-task", type=Path, nargs="+", help="print one row per task (seeds side by side)"
    )
    a = ap.parse_args()
    if a.table:
        print(table(a.table))
        return
    if a.by_task:
        print(by_task(a.by_task))
        return
    if a.out is None:
        ap.error("--out is required")
    files = write(a.out, a.seed, a.per_world)
    if a.tasks:
        keep = set(a.tasks.split(","))
        files = [f for f in files if f.stem in keep]
    if a.worlds:
        worlds_kept = set(a.worlds.split(","))
        files = [f for f in files if f.stem.rsplit("-", 1)[0] in worlds_kept]
    if a.witness:
        for f in files:
            if f.stem.rsplit("-", 1)[0] in ("cartpole", "mountaincar"):
                spec = yaml.safe_load(f.read_text())["spec"]
                print(f"{f.stem}: {'feasible' if witness(spec) else 'not shown'}: {spec}")
        return
    if not a.run:
        for f in files:
            print(f"{f.stem}: {yaml.safe_load(f.read_text())['spec']}")
        return
    lo, _, hi = a.seeds.partition("-")
    seeds = list(range(int(lo), int(hi) + 1)) if hi else [int(x) for x in a.seeds.split(",")]
    run(files, seeds, a.keep)


if __name__ == "__main__":
    main()
