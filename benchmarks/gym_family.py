"""A seeded family of tasks on third-party gymnasium worlds, each with defaults only (issue 27).

    python benchmarks/gym_family.py --seed 0 --out OUT/family            # write the tasks
    nice -n 10 python benchmarks/gym_family.py --seed 0 --out OUT/family --run --seeds 0-2 \\
        > OUT/family.jsonl                                                # train and judge each
    python benchmarks/gym_family.py --table OUT/family.jsonl             # the markdown table

Worlds (env files written next to the tasks, as a user would write them: YAML only):

* ``umaze``, ``medium``: gymnasium-robotics' PointMaze U-maze and Medium, the ball starting
  in a corner cell, ``at(cx, cy)`` within 0.4 of a point, the maze's walls from its own
  ``maze_map``. Tasks: one to three ``at`` targets at free cell centres, each a new cell,
  in every direction from the one before;
* ``acrobot``: gymnasium's Acrobot-v1 (Discrete), the elbow's height ``-cos(theta1)`` and the
  tip's as derived coordinates. Tasks: the elbow above a random height, then (half of
  them) down below another and slow, or the tip above a random height;
* ``mountaincar``: gymnasium's MountainCar-v0 (Discrete), ``left_of(p)``/``right_of(p)``
  half-spaces. Tasks: two to four swings alternating left and right, each further out.

Every task file says only ``env:``, ``spec:`` and a ``description:`` (no ``train:``
section: the kind's defaults and the world's time scale). ``--run`` trains each task at each
seed with ``dirl train --no-store`` in this process's interpreter, one after the other, and
prints one JSON row per run (the judged success on the task's 1000 fresh rollouts, its CI,
env steps, CPU seconds).
"""

from __future__ import annotations

import argparse
import json
import random
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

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


def family(seed: int, per_world: int) -> list[tuple[str, str, str, str]]:
    """(task name, world, spec, description) of the family drawn with ``seed``."""
    rng = random.Random(seed)
    out = []
    for world in ("umaze", "medium", "acrobot", "mountaincar"):
        seen: set[str] = set()
        while len([t for t in out if t[1] == world]) < per_world:
            if world in MAZES:
                spec, why = maze_task(world, rng)
            elif world == "acrobot":
                spec, why = acrobot_task(rng)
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


def run(files: list[Path], seeds: list[int]) -> None:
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0, help="the family's seed")
    ap.add_argument("--per-world", type=int, default=10)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--run", action="store_true", help="train every task at every --seeds")
    ap.add_argument("--seeds", default="0-2", help="training seeds: 0-2 or 0,3")
    ap.add_argument("--tasks", default="", help="only these task names (comma separated)")
    ap.add_argument("--table", type=Path, help="print the markdown table of a --run's rows")
    a = ap.parse_args()
    if a.table:
        print(table(a.table))
        return
    if a.out is None:
        ap.error("--out is required")
    files = write(a.out, a.seed, a.per_world)
    if a.tasks:
        keep = set(a.tasks.split(","))
        files = [f for f in files if f.stem in keep]
    if not a.run:
        for f in files:
            print(f"{f.stem}: {yaml.safe_load(f.read_text())['spec']}")
        return
    lo, _, hi = a.seeds.partition("-")
    seeds = list(range(int(lo), int(hi) + 1)) if hi else [int(x) for x in a.seeds.split(",")]
    run(files, seeds)


if __name__ == "__main__":
    main()
