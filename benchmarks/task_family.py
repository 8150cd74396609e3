"""Rooms tasks that are not in the repo: a random family and a fixed benchmark of edge shapes.

    python benchmarks/task_family.py random --n 30 --seed 0 --out OUT/random
    python benchmarks/task_family.py shapes --out OUT/shapes
    nice -n 10 dirl sweep OUT/random/*.yaml --seeds 0 1 2 --eval-episodes 1000 \\
        --backend process --jobs 1 --no-plots --out OUT/random-runs

Each task file says only ``env:``, ``spec:`` and ``seed:`` (the defaults a new user gets)
and a ``description:`` of how it was made. Every move goes through open doors of its world.

``random``: tasks of 2-4 segments from the start room, each segment one of: a move to a
neighbour room, a straight two-door move, a turning two-door move (to a diagonal room), an
obstacle move (straight through the middle room, avoiding its centre box), or a choice
between two such moves (followed by a room reachable from both, when there is one); the
worlds, directions and kinds drawn at random.

``shapes``: on each of the three rooms worlds, for each of the four directions, one task
per edge shape: straight (two doors in line), obstacle (the same, around the middle
room's centre box) and turning (two doors, turning left or right); the tested move is the
last segment, reached from the start room by a prefix of single moves.
"""

from __future__ import annotations

import argparse
import random
from collections import deque
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
WORLDS = ("rooms9", "rooms16-open", "rooms16-blocked")  # the env files of dirl_cli/data/envs
DIRS = {"up": (1, 0), "down": (-1, 0), "right": (0, 1), "left": (0, -1)}
START = (0, 0)


class World:
    def __init__(self, name: str):
        from dirl_cli.task.config import load_env_file

        env = load_env_file(ROOT / "dirl_cli" / "data" / "envs" / f"{name}.yaml")
        self.rows, self.cols = (int(x) for x in env.grid)
        self.name = name
        self.blocked = {frozenset(tuple(int(x) for x in r) for r in p) for p in env.blocked_doors}

    def inside(self, r):
        return 0 <= r[0] < self.rows and 0 <= r[1] < self.cols

    def open(self, a, b):
        """a and b are neighbours and the door between them is open."""
        near = abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1
        return near and self.inside(a) and self.inside(b) and frozenset((a, b)) not in self.blocked

    def step(self, r, d):
        return (r[0] + d[0], r[1] + d[1])

    def route(self, a, b):
        """A shortest route of open doors from a to b (a list of rooms), or None."""
        prev = {a: None}
        todo = deque([a])
        while todo:
            u = todo.popleft()
            for d in DIRS.values():
                v = self.step(u, d)
                if v not in prev and self.open(u, v):
                    prev[v] = u
                    todo.append(v)
        if b not in prev:
            return None
        out = [b]
        while prev[out[-1]] is not None:
            out.append(prev[out[-1]])
        return out[::-1]

    def moves(self, r):
        """(kind, text, end room) of every move of the random family from room r."""
        out = []
        for _name, d in DIRS.items():
            a = self.step(r, d)
            if not self.open(r, a):
                continue
            out.append(("single", f"reach{a}", a))
            b = self.step(a, d)
            if self.open(a, b):
                out.append(("straight", f"reach{b}", b))
                out.append(("obstacle", f"(reach{b} ensuring avoid{a})", b))
            for _name2, d2 in DIRS.items():
                if d2[0] * d[0] + d2[1] * d[1] != 0:
                    continue
                c = self.step(a, d2)
                if self.open(a, c) and c != r:
                    out.append(("turning", f"reach{c}", c))
        return out


def random_task(rng: random.Random) -> tuple[str, str, str]:
    """(world, spec, description) of one random task."""
    world = World(rng.choice(sorted(WORLDS)))
    here = START
    parts, kinds = [], []
    segments = rng.randint(2, 4)
    while len(parts) < segments:
        moves = [m for m in world.moves(here) if m[2] != START or rng.random() < 0.3]
        if not moves:
            break
        if rng.random() < 0.2 and len(moves) >= 2:  # a choice between two moves
            m1, m2 = rng.sample(moves, 2)
            if m1[2] == m2[2]:
                continue
            parts.append(f"({m1[1]} or {m2[1]})")
            kinds.append(f"choice({m1[0]}/{m2[0]})")
            joint = [m for m in world.moves(m1[2]) if m[0] == "single" and world.open(m2[2], m[2])]
            if not joint:
                break
            m = rng.choice(joint)
            parts.append(m[1])
            kinds.append("single")
            here = m[2]
            continue
        kind = rng.choice(sorted({m[0] for m in moves}))
        m = rng.choice([m for m in moves if m[0] == kind])
        parts.append(m[1])
        kinds.append(m[0])
        here = m[2]
    spec = "; ".join(parts)
    return world.name, spec, " ".join(kinds)


def shape_tasks() -> list[tuple[str, str, str, str]]:
    """(name, world, spec, description): straight, obstacle and turning moves in all four
    directions on every world, where its doors allow."""
    out = []
    for wname in sorted(WORLDS):
        w = World(wname)
        for dname, d in DIRS.items():
            done = set()
            # every start room that is reachable, in a fixed order; the first that fits wins
            rooms = sorted(
                ((r, c) for r in range(w.rows) for c in range(w.cols)),
                key=lambda x: (len(w.route(START, x) or [0] * 99), x),
            )
            for a in rooms:
                pre = w.route(START, a)
                if pre is None:
                    continue
                m = w.step(a, d)
                b = w.step(m, d)
                prefix = [f"reach{x}" for x in pre[1:]]
                if w.open(a, m) and w.open(m, b):
                    for kind, last in (
                        ("straight", f"reach{b}"),
                        ("obstacle", f"(reach{b} ensuring avoid{m})"),
                    ):
                        if kind not in done:
                            done.add(kind)
                            out.append((f"{wname}-{kind}-{dname}-{a[0]}{a[1]}", wname,
                                        "; ".join([*prefix, last]), f"{kind} {dname} from {a}"))  # fmt: skip
                for tname, t in DIRS.items():
                    if t[0] * d[0] + t[1] * d[1] != 0 or f"turn-{tname}" in done:
                        continue
                    c = w.step(m, t)
                    if w.open(a, m) and w.open(m, c):
                        done.add(f"turn-{tname}")
                        out.append((f"{wname}-turning-{dname}-{tname}-{a[0]}{a[1]}", wname,
                                    "; ".join([*prefix, f"reach{c}"]),
                                    f"turning {dname} then {tname} from {a}"))  # fmt: skip
    return out


def write(path: Path, world: str, spec: str, description: str) -> None:
    path.write_text(f'env: {world}\nspec: "{spec}"\ndescription: "{description}"\nseed: 0\n')


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("family", choices=["random", "shapes"])
    ap.add_argument("--n", type=int, default=30, help="random: number of tasks")
    ap.add_argument("--seed", type=int, default=0, help="random: the generator's seed")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.family == "random":
        rng = random.Random(args.seed)
        seen = set()
        i = 0
        while len(seen) < args.n:
            world, spec, desc = random_task(rng)
            if spec.count(";") < 1 or (world, spec) in seen:
                continue
            seen.add((world, spec))
            write(args.out / f"t{i:02d}-{world}.yaml", world, spec, desc)
            print(f"t{i:02d} {world}: {spec}   [{desc}]")
            i += 1
    else:
        for name, world, spec, desc in shape_tasks():
            write(args.out / f"{name}.yaml", world, spec, desc)
            print(f"{name}: {spec}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
