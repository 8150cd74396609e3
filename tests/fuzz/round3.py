"""Hostile inputs of issue 33, one per seed, deterministic: every field of every env kind
(gymnasium worlds over registered ids only, rooms, Fetch), edge store records and run
directories damaged by bytes, JSON edits and special files (FIFOs, self links, hard links
to a file outside, oversized sparse files), through the real `dirl` entry point in process
(``runner.run_cli``). Besides the fuzzer's judgement (no traceback, exit 0/1/2, CPU time,
peak memory), each case checks that no file outside its own folder changed: a sentinel
file beside every case, hard-linked into it where a case links out.

Kept apart from ``generate.py`` (its field lists are another change's); the classes here
use the same ``Case`` runner conventions.
"""

from __future__ import annotations

import hashlib
import json
import os
import random
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from tests.fuzz import runner
from tests.fuzz.generate import NUMBERS, ROOT

# ---------------------------------------------------------------- vocabularies

GYM_IDS = ["MountainCar-v0", "CartPole-v1", "Pendulum-v1", "MountainCarContinuous-v0",
           "Acrobot-v1", "NoSuchEnv-v0", "MountainCar", "Mountain Car!", "", "x" * 300,
           "GymV26Environment-v0", "gymnasium_robotics:NoSuch-v0", "ale_py:Pong-v5",
           "-v0", "CartPole-v1\x1b[31m"]  # fmt: skip
FETCH_IDS = ["FetchPickAndPlace-v4", "FetchPickAndPlace", "CartPole-v1", "Fetch Pick!", "",
             "FetchReach-v4", "FetchPush-v4", "FetchSlide-v4", "FetchPickAndPlace-v9"]  # fmt: skip
STRINGS = ["", "x", "state", "../../etc/passwd", "/etc/shadow", "/dev/zero", "{dir}/fifo",
           "{dir}/self", "{dir}/model.xml", "model.xml", "os:system", "mod:X-v0",
           "\x1b[2J\x07", "\u202e", "a" * 5000, "~/nothing.xml", "nul\0byte"]  # fmt: skip
WRAPPERS = ["TimeLimit", "FilterObservation", "FlattenObservation", "ClipAction",
            "RescaleAction", "RescaleObservation", "DtypeObservation", "ReshapeObservation",
            "RepeatAction", "NormalizeObservation", "RecordVideo", "os.system", ""]  # fmt: skip
FORMS = ["ball", "box", "halfspace", "all", "any", "not"]


def _value(r: random.Random, depth: int = 0):
    """A random YAML-able value (numbers from the shared adversarial list as text)."""
    k = r.randrange(9 if depth < 2 else 5)
    if k == 0:
        return r.choice([0, 1, -1, 2, 0.5, 1e308, -1e-320, 10**6, 2**63, 100_000])
    if k == 1:
        return r.choice(STRINGS)
    if k == 2:
        return r.choice([True, False, None])
    if k == 3:
        return [r.choice([0, 1, -1, 0.0]) for _ in range(r.choice([0, 1, 2, 3, 5]))]
    if k == 4:
        return r.choice(["[]", "{}", "[state, state]", "[0]", "[0, 0]"])
    if k in (5, 6):
        return [_value(r, depth + 1) for _ in range(r.randrange(4))]
    return {
        r.choice(["a", "shape", "key", "names", "x", "low", "high"]): _value(r, depth + 1)
        for _ in range(r.randrange(3))
    }


def _yaml(value) -> str:
    return json.dumps(value, ensure_ascii=False)  # JSON is YAML (flow style)


def _atoms(r: random.Random, dims: list) -> dict:
    out = {}
    for i in range(r.randrange(1, 3)):
        f = r.choice(FORMS)
        n = r.choice([1, 2, len(dims) or 1])
        d = [
            r.choice(dims) if dims and r.random() < 0.8 else r.choice([0, 5, -1, "zz"])
            for _ in range(n)
        ]
        nums = lambda d=d: [r.choice([0, 0.5, -0.5, 1, "p", ".nan"]) for _ in d]  # noqa: E731
        if f == "ball":
            body = {"dims": d, "center": nums(), "radius": r.choice([0.5, 0, -1, "p"])}
        elif f == "box":
            body = {"dims": d, "low": nums(), "high": nums()}
        elif f == "halfspace":
            body = {"dims": d, "normal": r.choice([nums(), [0] * len(d), []]),
                    "offset": r.choice([0, "p", 1e308])}  # fmt: skip
        elif f == "not":
            body = {"ball": {"dims": d, "center": nums(), "radius": 0.5}}
        else:
            body = [{"box": {"dims": d, "low": nums(), "high": nums()}}] * r.randrange(0, 3)
        out[f"a{i}"] = {"params": r.choice([["p"], [], ["p", "p"]]), f: body}
    return out


# ---------------------------------------------------------------- cases


@dataclass
class Case:
    kind: str
    args: list[str]  # {dir}: the case's folder
    prepare: Callable[[Path, dict[str, Path]], None]
    """Writes the case's files into its folder (given the prepared templates)."""


def _write(files: dict[str, str]) -> Callable[[Path, dict[str, Path]], None]:
    def prepare(where: Path, templates: dict[str, Path]) -> None:
        for rel, text in files.items():
            p = where / rel
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_text(
                text.replace("{dir}", str(where)), encoding="utf-8", errors="surrogatepass"
            )
        _specials(where)

    return prepare


def _specials(where: Path) -> None:
    """What the generated fields may name: a FIFO, a self link, a model file, and a
    hard link to the sentinel outside the case."""
    os.mkfifo(where / "fifo")
    (where / "self").symlink_to("self")
    (where / "model.xml").write_text("<mujoco/>")
    os.link(where.parent / "sentinel", where / "linked")


def gym_env(r: random.Random) -> Case:
    """A `kind: gymnasium` world over a registered id, every field drawn or mutated."""
    names = ["x", "v", "w", "z"][: r.choice([1, 2, 3, 4])]
    env: dict = {"kind": "gymnasium", "env_id": r.choice(GYM_IDS)}
    fields = {
        "kwargs": lambda: {
            r.choice(["xml_file", "env_id", "render_mode", "g", "max_speed"]): _value(r)
            for _ in range(r.randrange(1, 3))
        },
        "state": lambda: r.choice(["attributes", "replay", "restore", "mujoco", "", 3]),
        "state_attributes": lambda: r.choice(
            [["state"], ["state", "state"], [], ["nope"], ["_np_random"], "state", [1]]
        ),
        "reset_options": lambda: r.choice([{}, {"reset_cell": [9, 9]}, {"x": _value(r)}, []]),
        "wrappers": lambda: [
            r.choice(WRAPPERS)
            if r.random() < 0.4
            else {
                "name": r.choice(WRAPPERS),
                **{
                    k: _value(r)
                    for k in r.sample(
                        [
                            "shape",
                            "max_episode_steps",
                            "min_action",
                            "max_action",
                            "filter_keys",
                            "dtype",
                        ],
                        2,
                    )
                },
            }
            for _ in range(r.randrange(1, 3))
        ],
        "observation": lambda: r.choice(
            [[{"names": names}], [{"key": "a", "names": names}], [{"names": names * 2}], [], "x"]
        ),
        "pool": lambda: r.choice([1, 0, -1, 4096, 10**6, 2.5, "x"]),
        "plot": lambda: {"x": r.choice([*names, "nope"]), "y": r.choice(names)},
        "atoms": lambda: _atoms(r, names),
        "predicates": lambda: r.choice(["dirl_cli.predicates.rooms", "", "os"]),
        "description": lambda: r.choice(STRINGS),
    }
    for k in r.sample(sorted(fields), r.randrange(2, len(fields))):
        env[k] = fields[k]()
    env.setdefault("atoms", _atoms(r, names))
    spec = "; ".join(f"{a}(0.1)" if "p" in str(b.get("params")) else a
                     for a, b in list(env["atoms"].items())[: r.randrange(1, 3)]) or "a0"  # fmt: skip
    task = {
        "env": "env.yaml",
        "spec": spec,
        "train": {
            "episodes_per_edge": 5,
            "estimate_episodes": 2,
            "steps_per_edge": r.choice([5, 10, 0, -1, 10**9]),
        },
        "eval": {"episodes": 2},
    }
    if r.random() < 0.3:
        task["train"]["method"] = r.choice(["qrm", "crm", "hrm", "spectrl", "tltl", "ravi"])
    return Case(
        "gym_env",
        ["check", "{dir}/task.yaml"],
        _write({"env.yaml": _yaml(env), "task.yaml": _yaml(task)}),
    )


def rooms_env(r: random.Random) -> Case:
    base = json.loads(json.dumps(_rooms_base()))
    for k in r.sample(sorted(base), r.randrange(1, 4)):
        base[k] = _value(r) if r.random() < 0.5 else r.choice(NUMBERS)
    if r.random() < 0.3:
        base[r.choice(["kwargs", "pool", "state", "zzz"])] = _value(r)
    task = {
        "env": "env.yaml",
        "spec": r.choice(["reach(1, 0)", "reach(2, 2)", "avoid(0, 1)"]),
        "train": {"episodes_per_edge": 5, "estimate_episodes": 2},
    }
    return Case(
        "rooms_env",
        ["check", "{dir}/task.yaml"],
        _write({"env.yaml": _yaml(base), "task.yaml": _yaml(task)}),
    )


def _rooms_base() -> dict:
    import yaml

    return yaml.safe_load((ROOT / "envs" / "rooms9.yaml").read_text())


def fetch_env(r: random.Random) -> Case:
    import yaml

    env = yaml.safe_load((ROOT / "envs" / "fetch.yaml").read_text())
    env["gym_id"] = r.choice(FETCH_IDS)
    for k in r.sample(
        ["goals", "goal_eps", "gym_id", "name", "kwargs", "state"], r.randrange(0, 3)
    ):
        env[k] = _value(r)
    task = yaml.safe_load((ROOT / "specs" / "fetch" / "pick-and-place-static.yaml").read_text())
    task["env"] = "env.yaml"
    return Case("fetch_env", ["check", "{dir}/task.yaml"],
                _write({"env.yaml": _yaml(env), "task.yaml": _yaml(task)}))  # fmt: skip


# ---------------------------------------------------------------- damaged stores and runs


def _damage_file(r: random.Random, p: Path, where: Path) -> None:
    how = r.randrange(9)
    if p.is_symlink() or not p.is_file() or p.stat().st_nlink > 1 or p.stat().st_size > 1 << 20:
        return  # damaged already (a link, or grown to 3 GiB: never read back here)
    if how == 0:
        p.unlink()
        os.mkfifo(p)
    elif how == 1:
        p.unlink()
        p.symlink_to(p.name)
    elif how == 2:  # a hard link to the sentinel outside the case
        p.unlink()
        os.link(where.parent / "sentinel", p)
    elif how == 3:
        with open(p, "r+b") as f:
            f.truncate(r.choice([0, 7, 8, 3 << 30]))  # 3 GiB: sparse
    elif how == 4:
        raw = bytearray(p.read_bytes())
        for _ in range(r.randrange(1, 8)):
            if raw:
                raw[r.randrange(len(raw))] = r.randrange(256)
        p.write_bytes(bytes(raw))
    elif how == 5:
        p.write_bytes(r.randbytes(r.choice([1, 64, 4096])))
    elif how == 6:
        p.unlink()
        p.mkdir()
    elif how == 7:
        p.write_bytes((2**62).to_bytes(8, "little") + b"{}")
    else:
        p.write_text("[" * r.choice([65, 10_000]) + '"' + "x" * r.choice([1, 1 << 20]))


def _json_edit(r: random.Random, p: Path) -> None:
    if p.is_symlink() or not p.is_file() or p.stat().st_nlink > 1 or p.stat().st_size > 1 << 26:
        return
    try:
        doc = json.loads(p.read_text())
    except (ValueError, OSError, RecursionError):  # damaged already
        return
    todo = [doc]
    spots = []
    while todo:
        v = todo.pop()
        if isinstance(v, dict):
            spots += [(v, k) for k in v]
            todo.extend(v.values())
        elif isinstance(v, list):
            spots += [(v, i) for i in range(len(v))]
            todo.extend(v)
    for _ in range(r.randrange(1, 4)):
        if spots:
            obj, k = r.choice(spots)
            obj[k] = _value(r) if r.random() < 0.7 else "\x1b[2J\r\nsuccess 1.000\x07\u202e"
    p.write_text(json.dumps(doc))


def store_record(r: random.Random) -> Case:
    def prepare(where: Path, templates: dict[str, Path]) -> None:
        shutil.copytree(templates["store"], where / "store", symlinks=True)
        _specials(where)
        records = sorted((where / "store").glob("*/" + "?" * 64))
        for _ in range(r.randrange(1, 3)):
            d = r.choice(records)
            if d.is_symlink():  # made a link by an earlier damage
                continue
            if r.random() < 0.1:
                shutil.rmtree(d)
                d.symlink_to(d.name if r.random() < 0.5 else "../..")
                continue
            name = r.choice(["record.json", "policy.safetensors", "states.npy", "log.jsonl"])
            if name == "record.json" and r.random() < 0.5:
                _json_edit(r, d / name)
            else:
                _damage_file(r, d / name, where)
        if r.random() < 0.3:
            lock = r.choice(records).parent / (r.choice(records).name + ".lock")
            lock.unlink(missing_ok=True)
            r.choice(
                [
                    lambda: os.link(where.parent / "sentinel", lock),
                    lambda: os.mkfifo(lock),
                    lambda: lock.symlink_to(lock.name),
                ]
            )()

    cmd = r.choice(
        [
            ["store", "ls"],
            ["store", "du"],
            ["store", "gc", "--dry-run"],
            ["store", "gc"],
            ["store", "gc", "--older-than", "0s"],
        ]
    )
    return Case("store_record", [*cmd, "--store", "{dir}/store"], prepare)


def run_dir(r: random.Random) -> Case:
    def prepare(where: Path, templates: dict[str, Path]) -> None:
        shutil.copytree(templates["run"], where / "run", symlinks=True)
        _specials(where)
        files = sorted(p for p in (where / "run").rglob("*") if p.is_file())
        for _ in range(r.randrange(1, 3)):
            p = r.choice(files)
            if not p.exists() or p.is_symlink():
                continue
            if p.suffix in (".json", ".jsonl") and r.random() < 0.5:
                _json_edit(r, p)
            else:
                _damage_file(r, p, where)

    cmd = r.choice(
        [
            ["eval", "{dir}/run", "--episodes", "2"],
            ["eval", "{dir}/run", "--episodes", "2", "--json"],
            ["graph", "{dir}/run", "--format", "json"],
            ["export", "{dir}/run", "--verify", "0"],
            ["train", "--resume", "{dir}/run", "--quiet", "--no-store"],
        ]
    )
    return Case("run_dir", cmd, prepare)


CLASSES = [gym_env, gym_env, rooms_env, store_record, run_dir, store_record, run_dir]
"""Drawn by ``seed % len(CLASSES)``; Fetch (one MuJoCo build a case) with ``fetch_every``."""


def case(seed: int, fetch_every: int = 50) -> Case:
    r = random.Random(seed * 7919 + 33)
    if fetch_every and seed % fetch_every == fetch_every - 1:
        return fetch_env(r)
    return CLASSES[seed % len(CLASSES)](r)


# ---------------------------------------------------------------- templates and running


def templates(tmp: Path) -> dict[str, Path]:
    """A tiny complete rooms run and the edge store it filled (trained once)."""
    from dirl_cli.lifecycle.train import override, train
    from dirl_cli.store import EdgeStore
    from dirl_cli.task.config import load_task

    base = tmp / "templates"
    base.mkdir(parents=True, exist_ok=True)
    task = override(load_task(ROOT / "specs" / "rooms9" / "phi2.yaml"), episodes_per_edge=1200)
    train(task, base / "run", store=EdgeStore(base / "store"))
    return {"run": base / "run", "store": base / "store"}


SENTINEL = "outside every case: never changed\n"


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def check_case(seed: int, cases: Path, tmpl: dict[str, Path]) -> runner.Outcome:
    c = case(seed)
    where = cases / f"r{seed}"
    where.mkdir(parents=True)
    sentinel = cases / "sentinel"
    if not sentinel.exists():
        sentinel.write_text(SENTINEL)
    try:
        c.prepare(where, tmpl)
    except Exception as e:
        shutil.rmtree(where, ignore_errors=True)
        return runner.Outcome(seed, c.kind, 1, 0.0, "", f"generator: {e}")
    if _sha(sentinel) != hashlib.sha256(SENTINEL.encode()).hexdigest():
        sentinel.write_text(SENTINEL)  # the generator wrote through a link: not dirl
    before = _sha(sentinel), sorted(p.name for p in cases.parent.iterdir())
    args = [a.replace("{dir}", str(where)) for a in c.args]
    t0 = time.process_time()
    with runner.no_jobs():
        code, _, err, problem = runner.run_cli(args)
    dt = time.process_time() - t0
    after = _sha(sentinel), sorted(p.name for p in cases.parent.iterdir())
    if not problem and after != before:
        problem = "changed a file outside its folder"
    shutil.rmtree(where, ignore_errors=True)
    return runner.Outcome(seed, c.kind, code, dt, err[-500:], problem)


def run_many(seeds, cases: Path, tmpl: dict[str, Path], tally: runner.Tally | None = None):
    tally = tally or runner.Tally()
    for s in seeds:
        tally.outcomes.append(check_case(s, cases, tmpl))
        tally.peak_rss_mib = max(tally.peak_rss_mib, runner.rss_mib())
    return tally
