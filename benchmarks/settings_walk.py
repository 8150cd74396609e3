"""The walk of a ``train:`` setting from the YAML text to the place the learner uses it.

    PYTHONPATH=. python benchmarks/settings_walk.py           # every setting of SENTINEL
    PYTHONPATH=/tmp/base python benchmarks/settings_walk.py   # the same walks in another tree
    PYTHONPATH=. python benchmarks/settings_walk.py train.ars.step_size --json

A setting is given a value no default has (``SENTINEL``) in a tiny 9-rooms task; the task
is loaded (``task.config.load_task``) and trained (``lifecycle.train.train``) under
``sys.setprofile`` until the function that uses it (``USE``) is called. Every call of a
dirl_cli function one of whose arguments *handles the setting* is an event in the
function's module (a room), and so is the return of one called without it whose result
handles it (where the setting is made: an edge's step limit worked out). Handling the
setting means being its value, a mapping that holds its key with that value, or a
dataclass whose field of that name holds it (the config object carrying it:
``TrainConfig``, ``ARSConfig``; not the whole task file or task, which nearly every step of
a run carries). The walk starts where the file's ``train:`` section is first handed on
(the YAML parser builds it in place) and is the rooms of the events in order, a stay being
consecutive events in one room; a *return* is a stay in a room the walk had left. The
rooms, the stays and the returns are printed (``--json``: one row per setting).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]

SENTINEL: dict[str, Any] = {
    "train.steps_per_edge": 23,
    "train.episodes_per_edge": 46,
    "train.estimate_episodes": 37,
    "train.ars.step_size": 0.0173,
    "train.ars.directions": 29,
}
"""Each setting walked, with a value it has nowhere else in the run."""

KEYS: dict[str, tuple[str, ...]] = {"train.steps_per_edge": ("steps_per_edge", "horizon")}
"""Names a setting goes by on its way besides its own (an edge's ``horizon`` is its step
limit, ``steps_per_edge``)."""

USE: dict[str, str] = {
    "train.steps_per_edge": "dirl_cli.algos.ars:learn",
    "train.episodes_per_edge": "dirl_cli.algos.ars:learn",
    "train.estimate_episodes": "dirl_cli.methods.edges:estimate",
    "train.ars.step_size": "dirl_cli.algos.ars:v2t_update",
    "train.ars.directions": "dirl_cli.algos.ars:learn",
}
"""Where the learner (or the edge it learns) uses the setting: the walk ends at its call."""

TASK = """name: walk
env: {env}
spec: reach(1, 0)
train:
  episodes_per_edge: 46
  estimate_episodes: 37
  steps_per_edge: 23
  ars:
    step_size: 0.0173
    directions: 29
    top: 2
eval:
  episodes: 5
  horizon: 55
"""


class _Arrived(BaseException):
    """Raised from the profiler at the use: the walk is over, training stops there."""


def _keys(setting: str) -> tuple[str, ...]:
    return KEYS.get(setting, (setting.rsplit(".", 1)[1],))


def _same(x: Any, value: Any) -> bool:
    return type(x) is type(value) and x == value


def handles(x: Any, keys: tuple[str, ...], value: Any) -> bool:
    """Whether ``x`` is the setting's value, a mapping holding ``key: value``, a
    dataclass whose field ``key`` holds ``value`` (``key`` one of ``keys``)."""
    try:
        if _same(x, value):
            return True

        if isinstance(x, dict):
            return any(_same(x.get(k), value) for k in keys)
        if dataclasses.is_dataclass(x) and not isinstance(x, type):
            names = {f.name for f in dataclasses.fields(x)}
            return any(k in names and _same(getattr(x, k), value) for k in keys)
    except Exception:  # an object that cannot be compared is no carrier
        return False
    return False


def _package() -> Path:
    """The folder of the dirl_cli imported (this tree, or another on PYTHONPATH)."""
    import dirl_cli

    return Path(dirl_cli.__file__).resolve().parent


def _module(filename: str) -> str:
    rel = Path(filename).resolve().relative_to(_package().parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def walk(setting: str) -> list[tuple[str, str]]:
    """(module, function) of every event of the walk of ``setting``, in order."""
    from dirl_cli.lifecycle.train import train
    from dirl_cli.task.config import load_task

    keys, value, use = _keys(setting), SENTINEL[setting], USE[setting]
    events: list[tuple[str, str]] = []
    modules: dict[str, str] = {}
    handed: set[int] = set()  # frames called with the setting
    package = str(_package())

    def profile(frame, event, arg):
        if event not in ("call", "return"):
            return
        code = frame.f_code
        if not code.co_filename.startswith(package):
            return
        mod = modules.get(code.co_filename)
        if mod is None:
            mod = modules[code.co_filename] = _module(code.co_filename)
        name = code.co_qualname
        if event == "call":
            if f"{mod}:{name}" == use:
                events.append((mod, name))
                sys.setprofile(None)
                raise _Arrived
            n = code.co_argcount + code.co_kwonlyargcount
            n += bool(code.co_flags & 0x04) + bool(code.co_flags & 0x08)
            args = [frame.f_locals.get(v) for v in code.co_varnames[:n]]
            if any(handles(a, keys, value) for a in args):
                handed.add(id(frame))
                events.append((mod, name))
        elif id(frame) in handed:
            handed.discard(id(frame))
        elif handles(arg, keys, value):  # made here: the setting leaves a function it never entered
            events.append((mod, name))

    with tempfile.TemporaryDirectory() as tmp:
        task_file = Path(tmp) / "walk.yaml"
        task_file.write_text(TASK.format(env=ROOT / "envs" / "rooms9.yaml"))
        sys.setprofile(profile)
        try:
            task = load_task(task_file)
            train(task, Path(tmp) / "run")
        except _Arrived:
            pass
        finally:
            sys.setprofile(None)
    if not events or f"{events[-1][0]}:{events[-1][1]}" != use:
        raise SystemExit(f"{setting}: the walk never reached {use}")
    return events


def stays(events: list[tuple[str, str]]) -> list[tuple[str, list[str]]]:
    """Consecutive events in one module, with their functions."""
    out: list[tuple[str, list[str]]] = []
    for mod, fn in events:
        if out and out[-1][0] == mod:
            if fn not in out[-1][1]:
                out[-1][1].append(fn)
        else:
            out.append((mod, [fn]))
    return out


def returns(walked: list[tuple[str, list[str]]]) -> int:
    """Stays in a module the walk had left."""
    return len(walked) - len({m for m, _ in walked})


def measure(setting: str) -> dict[str, Any]:
    walked = stays(walk(setting))
    return {
        "setting": setting,
        "stays": len(walked),
        "rooms": len({m for m, _ in walked}),
        "returns": returns(walked),
        "walk": [f"{m.removeprefix('dirl_cli.')} ({', '.join(fns)})" for m, fns in walked],
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("settings", nargs="*", metavar="SETTING", help=", ".join(SENTINEL))
    ap.add_argument("--json", action="store_true", help="one JSON row per setting")
    args = ap.parse_args(argv)
    unknown = [s for s in args.settings if s not in SENTINEL]
    if unknown:
        ap.error(f"no walk for {unknown[0]} (one of {', '.join(SENTINEL)})")
    for setting in args.settings or list(SENTINEL):
        row = measure(setting)
        if args.json:
            print(json.dumps(row))
            continue
        print(f"{setting}: {row['stays']} stays in {row['rooms']} rooms, {row['returns']} returns")
        for i, stay in enumerate(row["walk"], 1):
            print(f"  {i:2d}. {stay}")


if __name__ == "__main__":
    main()
