"""A seeded family of rooms tasks with long edges and turns inside avoided rooms, on new
rooms-kind worlds as well as the shipped ones (issue 29).

    python benchmarks/rooms_family.py --seed 0 --out OUT/family
    nice -n 10 python benchmarks/rooms_reach.py OUT/family/*.yaml --seeds 0-2 > OUT/family.jsonl
    python benchmarks/rooms_family.py --issue --out OUT/issue   # the tasks issue 29 measured
    python benchmarks/rooms_family.py --shipped-defaults --out OUT/shipped-defaults

Worlds: the shipped rooms9, rooms16-blocked and rooms16-open, and three written here:
``rooms25-closed`` (5 x 5, a seeded third of the doors closed, every room still connected),
``rooms9-side12`` (3 x 3 rooms of side 12, walls 2, doors [5, 7], the doors of rooms9
closed) and ``rooms16-side12`` (4 x 4 rooms of side 12, the doors of rooms16-blocked
closed). Each task file says only ``env:``, ``spec:`` and ``seed:`` (the defaults a new user
gets) and a ``description:`` of how it was made.

Kinds (the target's distance in doors is counted through open doors only):

* ``long``: one edge from the start room to a room 3 or 4 doors away;
* ``longer``: one edge from the start room to a room 5 to 7 doors away (DiRL splits it into
  legs through the world's waypoints);
* ``long-after``: a move to a neighbour room, then one edge to a room 3 to 7 doors from it;
* ``turn``: ``(reach(T) ensuring avoid(M))`` where M is a neighbour of the start room and T
  a neighbour of M in another direction: the route turns inside the avoided room, round its
  centre box;
* ``turn-after``: a move to a neighbour room first, then such a turn.

Every task is checked with ``dirl check``'s test (:func:`dirl_cli.task.regions.empty_regions`):
none is refused.
"""

from __future__ import annotations

import argparse
import random
from collections import deque
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ("rooms9", "rooms16-blocked", "rooms16-open")
DIRS = ((1, 0), (-1, 0), (0, 1), (0, -1))


def new_worlds(rng: random.Random) -> dict[str, dict]:
    """The env definitions written next to the tasks."""
    doors = [((r, c), (r + dr, c + dc)) for r in range(5) for c in range(5)
             for dr, dc in ((1, 0), (0, 1)) if r + dr < 5 and c + dc < 5]  # fmt: skip
    closed: list = []
    for d in rng.sample(doors, len(doors)):
        if len(closed) >= len(doors) // 3:
            break
        if _connected(5, 5, [*closed, d]):
            closed.append(d)
    rooms9 = [[[0, 1], [1, 1]], [[0, 2], [1, 2]], [[1, 1], [2, 1]]]
    blocked16 = [[[0, 1], [1, 1]], [[0, 2], [1, 2]], [[1, 3], [2, 3]], [[2, 2], [3, 2]]]
    return {
        "rooms25-closed": {
            "kind": "rooms", "name": "rooms25-closed", "grid": [5, 5],
            "description": "5 x 5 rooms, a seeded third of the doors closed",
            "blocked_doors": [[list(a), list(b)] for a, b in closed],
        },
        "rooms9-side12": {
            "kind": "rooms", "name": "rooms9-side12", "grid": [3, 3], "room_size": 12,
            "wall": 2, "door": [5, 7], "blocked_doors": rooms9,
            "description": "3 x 3 rooms of side 12 with the doors of rooms9 closed",
        },
        "rooms16-side12": {
            "kind": "rooms", "name": "rooms16-side12", "grid": [4, 4], "room_size": 12,
            "wall": 2, "door": [5, 7], "blocked_doors": blocked16,
            "description": "4 x 4 rooms of side 12 with the doors of rooms16-blocked closed",
        },
    }  # fmt: skip


def _connected(rows: int, cols: int, closed) -> bool:
    shut = {frozenset(d) for d in closed}
    seen, todo = {(0, 0)}, deque([(0, 0)])
    while todo:
        r, c = todo.popleft()
        for dr, dc in DIRS:
            n = (r + dr, c + dc)
            if (
                0 <= n[0] < rows
                and 0 <= n[1] < cols
                and n not in seen
                and frozenset(((r, c), n)) not in shut
            ):
                seen.add(n)
                todo.append(n)
    return len(seen) == rows * cols


class Layout:
    def __init__(self, env: dict):
        self.rows, self.cols = (int(x) for x in env["grid"])
        self.shut = {
            frozenset(tuple(int(x) for x in r) for r in p) for p in env.get("blocked_doors", [])
        }
        self.start = tuple(int(x) for x in env.get("start_room", (0, 0)))

    def neighbours(self, r):
        for dr, dc in DIRS:
            n = (r[0] + dr, r[1] + dc)
            if (
                0 <= n[0] < self.rows
                and 0 <= n[1] < self.cols
                and frozenset((r, n)) not in self.shut
            ):
                yield n

    def doors_from(self, a) -> dict:
        dist, todo = {a: 0}, deque([a])
        while todo:
            u = todo.popleft()
            for v in self.neighbours(u):
                if v not in dist:
                    dist[v] = dist[u] + 1
                    todo.append(v)
        return dist


def _room(r) -> str:
    return f"reach({r[0]}, {r[1]})"


def _turns(lay: Layout, a):
    """(M, T): M a neighbour of a, T a neighbour of M in another direction than a -> M."""
    out = []
    for m in lay.neighbours(a):
        d1 = (m[0] - a[0], m[1] - a[1])
        for t in lay.neighbours(m):
            d2 = (t[0] - m[0], t[1] - m[1])
            if t != a and d2 != d1:
                out.append((m, t))
    return out


def tasks(world: str, env: dict, rng: random.Random) -> list[tuple[str, str]]:
    """(kind, spec) of the tasks drawn in one world: two long edges (3-4 doors), one longer
    edge (5-7 doors), one long edge after a move, two turns in an avoided room and one turn
    after a move (where the world has them)."""
    lay = Layout(env)
    s = lay.start
    dist = lay.doors_from(s)
    out: list[tuple[str, str]] = []
    far = sorted(r for r, d in dist.items() if d in (3, 4))
    for t in rng.sample(far, min(2, len(far))):
        out.append(("long", _room(t)))
    farther = sorted(r for r, d in dist.items() if 5 <= d <= 7)
    if farther:
        out.append(("longer", _room(rng.choice(farther))))
    firsts = sorted(lay.neighbours(s))
    rng.shuffle(firsts)
    for n in firsts:
        far_n = sorted(r for r, d in lay.doors_from(n).items() if 3 <= d <= 7 and r != s)
        if far_n:
            out.append(("long-after", f"{_room(n)}; {_room(rng.choice(far_n))}"))
            break
    turns = sorted(_turns(lay, s))
    for m, t in rng.sample(turns, min(2, len(turns))):
        out.append(("turn", f"({_room(t)} ensuring avoid({m[0]}, {m[1]}))"))
    for n in firsts:
        later = sorted((m, t) for m, t in _turns(lay, n) if m != s)
        if later:
            m, t = rng.choice(later)
            out.append(("turn-after", f"{_room(n)}; ({_room(t)} ensuring avoid({m[0]}, {m[1]}))"))
            break
    return out


ISSUE_TASKS = (
    ("1-uturn-a", "rooms16-blocked", "reach(0, 1); reach(1, 1)"),
    ("1-uturn-b", "rooms16-blocked", "reach(0, 2); reach(1, 2)"),
    ("1-side12-straight", "rooms9-side12", "reach(2, 0)"),
    ("2-six-doors", "rooms16-blocked", "reach(3, 3)"),
    ("2-six-doors-split", "rooms16-blocked", "reach(1, 1); reach(2, 2); reach(3, 3)"),
    ("3-turn-rooms9", "rooms9", "(reach(1, 1) ensuring avoid(1, 0))"),
    ("3-turn-rooms16-blocked", "rooms16-blocked", "(reach(1, 1) ensuring avoid(1, 0))"),
    ("4-empty-branch", "rooms9", "(reach(1, 1) & avoid(1, 1)) or reach(0, 1)"),
)
"""The trainable tasks of issue 29's items 1-4 (the split of item 2 is the one dirl prints)."""
IMPOSSIBLE = (
    ("4-sealed-start", "sealed", "reach(1, 1)"),
    ("4-cut-off-room", "rooms25-closed-cut", "reach(4, 4)"),
    ("4-avoided-start", "rooms9", "reach(0, 2) ensuring avoid(0, 0)"),
    ("4-avoided-start-split", "rooms9", "(reach(0, 1); reach(0, 2)) ensuring avoid(0, 0)"),
    ("4-no-branch", "rooms25-closed-cut", "reach(4, 4) or reach(3, 4)"),
)
"""Tasks of item 4 that no policy can satisfy: `dirl check` refuses each (exit 1)."""


def issue(out: Path, rng: random.Random) -> int:
    """Write the tasks of issue 29 (trainable: ``i*.yaml``; impossible: ``x*.yaml``)."""
    (out / "envs").mkdir(parents=True, exist_ok=True)
    envs = new_worlds(rng)
    envs["sealed"] = {"kind": "rooms", "name": "sealed", "grid": [3, 3],
                      "blocked_doors": [[[0, 0], [0, 1]], [[0, 0], [1, 0]]]}  # fmt: skip
    envs["rooms25-closed-cut"] = {"kind": "rooms", "name": "rooms25-closed-cut", "grid": [5, 5],
                                  "blocked_doors": [[[3, 4], [4, 4]], [[4, 3], [4, 4]],
                                                    [[2, 4], [3, 4]], [[3, 3], [3, 4]]]}  # fmt: skip
    for name, env in envs.items():
        (out / "envs" / f"{name}.yaml").write_text(yaml.safe_dump(env, sort_keys=False))
    for prefix, group in (("i", ISSUE_TASKS), ("x", IMPOSSIBLE)):
        for label, world, spec in group:
            (out / f"{prefix}{label}.yaml").write_text(yaml.safe_dump(
                {"env": world, "spec": spec, "seed": 0, "description": f"issue 29, item {label}"},
                sort_keys=False))  # fmt: skip
    print(f"{len(ISSUE_TASKS)} trainable and {len(IMPOSSIBLE)} impossible tasks in {out}")
    return 0


def shipped_defaults(out: Path) -> int:
    """Write the shipped rooms specs with every setting taken out (``env``, ``spec``, ``seed``)."""
    out.mkdir(parents=True, exist_ok=True)
    files = sorted((ROOT / "dirl_cli" / "data" / "specs").glob("rooms*/*.yaml"))
    for f in files:
        d = yaml.safe_load(f.read_text())
        (out / f"{f.parent.name}-{f.name}").write_text(yaml.safe_dump(
            {"env": d["env"], "spec": d["spec"], "seed": 0,
             "description": f"{f.parent.name}/{f.name} at the defaults"}, sort_keys=False))  # fmt: skip
    print(f"{len(files)} tasks in {out}")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--issue", action="store_true", help="write the tasks issue 29 measured")
    ap.add_argument("--shipped-defaults", action="store_true",
                    help="write the shipped rooms specs with no settings")  # fmt: skip
    args = ap.parse_args()
    rng = random.Random(args.seed)
    if args.issue:
        return issue(args.out, rng)
    if args.shipped_defaults:
        return shipped_defaults(args.out)
    (args.out / "envs").mkdir(parents=True, exist_ok=True)
    worlds = {}
    for name in SHIPPED:
        worlds[name] = yaml.safe_load(
            (ROOT / "dirl_cli" / "data" / "envs" / f"{name}.yaml").read_text()
        )
    for name, env in new_worlds(rng).items():
        (args.out / "envs" / f"{name}.yaml").write_text(yaml.safe_dump(env, sort_keys=False))
        worlds[name] = env
    from dirl_cli.task.config import load_task
    from dirl_cli.task.regions import empty_regions

    n = 0
    for name, env in worlds.items():
        for kind, spec in tasks(name, env, rng):
            n += 1
            f = args.out / f"f{n:02d}-{name}-{kind}.yaml"
            f.write_text(yaml.safe_dump({"env": name, "spec": spec, "seed": 0,
                                         "description": f"{kind} task in {name} (rooms_family.py --seed {args.seed})"},
                                        sort_keys=False))  # fmt: skip
            report = empty_regions(load_task(f))
            if report is not None and report.blocks_every_path:
                raise SystemExit(f"{f}: refused by dirl check: {report.lines()[0]}")
    print(f"{n} tasks in {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
