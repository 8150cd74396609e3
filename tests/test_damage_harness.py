"""The damaged-run harness over every method's run (issue 19).

One tiny complete run and one interrupted run per method (9-rooms phi2, the tiny settings of
``tests/methods/test_conformance.py``); each case copies it, applies one kind of damage and
runs one command (`dirl eval --episodes 5`, `dirl graph`, `dirl export`, `dirl train
--resume`) in this process. Every case must end either

- with exit code 1 and a one-line ``error:`` message (a located YAML error may add the line
  it points at and a caret), never a traceback, or
- with exit code 0 and the undamaged run's result (the same output; for a resume, the same
  policies and record as the undamaged resume), where the damage does not touch what the
  command reads (garbage in curve.jsonl for `eval`, say): never a number computed from
  damaged content;

and no file outside the run may change (a symlink out of the run leaves its target as it
was). The damage kinds are generic over the method's files: the run files every run holds
(``layout.FILES``) and the files inside its declared folders (``METHODS[m].folders``).
Tensor damage is rehashed, so the checksum checks pass and the content checks must catch it.

The default run takes a slice (a few kinds, one file each, every method and command); the
full grid (every kind x every file x every method x every command) is ``slow``: its figures
are in docs/security.md.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("torch")  # export

from dirl_cli.core.registry import METHODS
from dirl_cli.lifecycle.train import train
from dirl_cli.run import layout
from dirl_cli.task.config import load_task
from tests.methods.test_conformance import (
    InterruptAfterSave,
    fingerprint,
    task_text,
    tree,
)
from tests.test_method_files import _damage_tensor, _rehash
from tests.test_run_integrity import _link_out, cli

NAMES = list(METHODS)
COMMANDS = {
    "eval": ["eval", "{run}", "--episodes", "5", "--json"],
    "graph": ["graph", "{run}", "--format", "json"],
    "export": ["export", "{run}", "--verify", "0"],
    "resume": ["train", "--resume", "{run}", "--quiet"],
}


class MethodRuns:
    """A method's complete run (eval, graph, export) and interrupted run (resume), and the
    undamaged result of each command on a copy."""

    def __init__(self, base: Path, method: str):
        self.method = method
        base.mkdir(parents=True)
        task_file = base / "task.yaml"
        task_file.write_text(task_text("rooms", method))
        self.full, self.stopped = base / "full", base / "stopped"
        train(load_task(task_file), self.full)
        with pytest.raises(KeyboardInterrupt):
            train(load_task(task_file), self.stopped, callback=InterruptAfterSave())
        self.expected: dict[str, tuple] = {}

    def source(self, command: str) -> Path:
        return self.stopped if command == "resume" else self.full

    def files(self, command: str) -> list[str]:
        """The run files and the method's files of the command's run (not the lock)."""
        return [rel for rel in tree(self.source(command)) if rel != layout.LOCK]

    def method_files(self, command: str) -> list[str]:
        folders = METHODS[self.method].folders
        return [rel for rel in self.files(command) if layout.in_folders(rel, folders)]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    cache: dict[str, MethodRuns] = {}

    def get(method: str) -> MethodRuns:
        if method not in cache:
            cache[method] = MethodRuns(tmp_path_factory.mktemp("harness") / method, method)
        return cache[method]

    return get


# ------------------------------------------------------------------ the damage kinds
# Each takes (run, target) and damages the copy; target is a file of the run (file kinds),
# a tensor file (tensor kinds) or None (the kinds that edit one known file).


def _manifest(d: Path) -> dict:
    return json.loads((d / layout.MANIFEST).read_text())


def _save_manifest(d: Path, m: dict) -> None:
    (d / layout.MANIFEST).write_text(json.dumps(m, indent=2))


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def truncate(d: Path, rel: str) -> None:
    data = (d / rel).read_bytes()
    (d / rel).write_bytes(data[: len(data) // 2])


def empty(d: Path, rel: str) -> None:
    (d / rel).write_bytes(b"")


def garbage(d: Path, rel: str) -> None:
    size = max(16, (d / rel).stat().st_size)
    (d / rel).write_bytes(np.random.default_rng(0).bytes(size))


def delete(d: Path, rel: str) -> None:
    (d / rel).unlink()


def directory(d: Path, rel: str) -> None:
    (d / rel).unlink()
    (d / rel).mkdir()
    (d / rel / "inside").write_text("a folder where a file was")


def symlink_out(d: Path, rel: str) -> None:
    _link_out(d, rel, d.parent / "outside" / rel.replace("/", "_"))


def _tensor(how: str):
    def damage(d: Path, rel: str) -> None:
        path = d / rel
        if rel.endswith(".npy"):
            a = np.load(path, allow_pickle=False)
            if how == "shape":
                a = np.zeros((*a.shape[:-1], a.shape[-1] + 1) if a.ndim else (2,))
            elif how in ("nan", "inf"):
                a = a.astype(np.float64)
                if a.size == 0:
                    a = np.zeros((1, *a.shape[1:]) if a.ndim else (1,))
                a.flat[0] = np.nan if how == "nan" else np.inf
            else:
                a = a.astype(how)
            np.save(path, a, allow_pickle=False)
        elif how == "shape":
            from safetensors.numpy import load, save

            t = load(path.read_bytes())
            key = next(k for k, v in t.items() if v.ndim)
            t[key] = np.zeros((*t[key].shape[:-1], t[key].shape[-1] + 1), t[key].dtype)
            path.write_bytes(save(t))
        else:
            _damage_tensor(path, how)
        _rehash(d, rel)

    return damage


def _set(**fields):
    def damage(d: Path, _: None) -> None:
        _save_manifest(d, {**_manifest(d), **fields})

    return damage


def other_method(d: Path, _: None) -> None:
    m = _manifest(d)
    m["method"] = "qrm" if m["method"] == "dirl" else "dirl"
    _save_manifest(d, m)


def missing_edge(d: Path, _: None) -> None:
    _save_manifest(d, {**_manifest(d), "path": [0, 99], "path_edges": ["0-99"]})


def _recorded_file(d: Path, x, relink=None) -> str | None:
    """The first file of the run a field of the manifest names (by a relative path),
    that field given ``relink(path)`` when asked."""
    items = x.items() if isinstance(x, dict) else enumerate(x) if isinstance(x, list) else ()
    for k, v in items:
        if isinstance(v, str) and not os.path.isabs(v) and "/" in v and (d / v).is_file():
            if relink:
                x[k] = relink(v)
            return v
        found = _recorded_file(d, v, relink)
        if found:
            return found
    return None


def dotdot_path(d: Path, _: None) -> None:
    """The first recorded file of the manifest names a copy of itself outside the run
    (a ``../`` path)."""

    def relink(v: str) -> str:
        outside = d.parent / "outside" / Path(v).name
        outside.parent.mkdir(exist_ok=True)
        shutil.copy(d / v, outside)
        return os.path.relpath(outside, d)

    m = _manifest(d)
    assert _recorded_file(d, m, relink)
    _save_manifest(d, m)


def _yaml_edit(name: str, edit, rehash: bool):
    def damage(d: Path, _: None) -> None:
        doc = yaml.safe_load((d / name).read_text())
        edit(doc)
        (d / name).write_text(yaml.safe_dump(doc, sort_keys=False))
        if rehash:
            m = _manifest(d)
            m[f"{Path(name).stem}_sha256"] = _sha(d / name)
            _save_manifest(d, m)

    return damage


def _horizon(doc: dict) -> None:
    doc.setdefault("eval", {})["horizon"] = 10**12


def _spec(doc: dict) -> None:
    doc["spec"] = "reach(0, 1)"


def _room_size(doc: dict) -> None:
    doc["room_size"] = 12


def fifo(d: Path, rel: str) -> None:
    """A FIFO where the file was: opened for reading it would block forever."""
    (d / rel).unlink()
    os.mkfifo(d / rel)


def self_link(d: Path, rel: str) -> None:
    """A symlink to itself: every resolve of it loops."""
    (d / rel).unlink()
    (d / rel).symlink_to((d / rel).name)


def hard_link_out(d: Path, rel: str) -> None:
    """The run's file hard-linked to a file outside the run (same bytes, one inode): a
    command that wrote into the file in place would change the outside file."""
    outside = d.parent / "outside" / rel.replace("/", "_")
    outside.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(d / rel, outside)
    (d / rel).unlink()
    os.link(outside, d / rel)


def curve_garbage(d: Path, _: None) -> None:
    with open(d / layout.CURVE, "ab") as f:
        f.write(b'{"env_steps": NaN, "success": "x"\n\x00\xff garbage\n')


FILE_KINDS = {"truncate": truncate, "empty": empty, "garbage": garbage, "delete": delete,
              "directory": directory, "symlink out": symlink_out}  # fmt: skip
LINK_KINDS = {"fifo": fifo, "self link": self_link, "hard link out": hard_link_out}
"""Special files in every position, the run's `lock` included (it is written in place)."""
TENSOR_KINDS = {f"tensor {how}": _tensor(how)
                for how in ("nan", "inf", "float16", "int64", "shape")}  # fmt: skip
ONE_KINDS = {
    "manifest method": other_method,
    "manifest status": _set(status="bogus"),
    "manifest total_env_steps -1": _set(total_env_steps=-1),
    "manifest total_env_steps NaN": _set(total_env_steps=float("nan")),
    "manifest trained_env_steps above the total": _set(trained_env_steps=10**15),
    "manifest path to a missing edge": missing_edge,
    "manifest unknown key": _set(zzz_unknown={"a": 1}),
    "manifest seed a string": _set(seed="zero"),
    "manifest edges a list": _set(edges=[]),
    "manifest method_data a string": _set(method_data="x"),
    "manifest file path ../": dotdot_path,
    "task.yaml horizon": _yaml_edit(layout.TASK, _horizon, False),
    "task.yaml horizon, rehashed": _yaml_edit(layout.TASK, _horizon, True),
    "task.yaml spec, rehashed": _yaml_edit(layout.TASK, _spec, True),
    "env.yaml room_size": _yaml_edit(layout.ENV, _room_size, False),
    "env.yaml room_size, rehashed": _yaml_edit(layout.ENV, _room_size, True),
    "curve.jsonl garbage": curve_garbage,
}
KINDS = {**FILE_KINDS, **LINK_KINDS, **TENSOR_KINDS, **ONE_KINDS}
# Harmless damage (exit 0 with the undamaged result is right): an unknown manifest key
# (ignored) and damage to files a command does not read: the curve (eval then rolls out
# again rather than reuse the training's judgement) and the logs for eval, graph and export,
# the tensors for graph, the checkpoint a complete QRM/CRM/HRM run keeps but no longer records.


def targets(r: MethodRuns, kind: str, command: str, every: bool) -> list[str | None]:
    if kind == "manifest file path ../":  # an interrupted QRM/CRM/HRM run names no file
        d = r.source(command)
        return [None] if _recorded_file(d, _manifest(d)) else []
    if kind in ONE_KINDS:
        return [None]
    if kind in TENSOR_KINDS:
        files = [f for f in r.method_files(command) if f.endswith((".npy", ".safetensors"))]
    elif kind in LINK_KINDS and (r.source(command) / layout.LOCK).is_file():
        files = [layout.LOCK, *r.files(command)]
    else:
        files = r.files(command)
    return files if every else files[:1] + r.method_files(command)[:1]


# ------------------------------------------------------------------ one case


def _undamaged(r: MethodRuns, command: str, base: Path, run_cli) -> tuple:
    if command not in r.expected:
        r.expected[command] = _run(r, command, base / "undamaged", None, None, run_cli)
        assert r.expected[command][0] in (0, 1) and not r.expected[command][3], r.expected[command]
    return r.expected[command]


def _run(r: MethodRuns, command: str, case: Path, kind: str | None, target: str | None, run_cli):
    """(exit code, the result when it succeeded, stderr, whether a file outside the run
    changed); an exception out of the CLI is exit code None (a traceback)."""
    d = case / "run"
    shutil.copytree(r.source(command), d, symlinks=True)
    if kind is not None:
        KINDS[kind](d, target)
    outside = case / "outside"
    before = tree(outside) if outside.exists() else {}

    def hang(*_):
        raise TimeoutError("the command ran 120 s: a hang (a FIFO opened for reading?)")

    old = signal.signal(signal.SIGALRM, hang)
    signal.alarm(120)
    try:
        code, out, err = run_cli(*[a.format(run=d) for a in COMMANDS[command]])
    except Exception as e:  # what the user would see as a traceback
        code, out, err = None, "", f"Traceback: {type(e).__name__}: {e}"
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    changed = (tree(outside) if outside.exists() else {}) != before
    if code == 0:
        try:
            return code, _result(command, d, out), err, changed
        except Exception as e:  # a damaged file left behind by a success
            return code, f"unreadable result: {type(e).__name__}: {e}", err, changed
    return code, None, err, changed


def _result(command: str, d: Path, out: str):
    """What a command that succeeded gave: eval's numbers (whether they were rolled out
    again or reused from training aside), the graph, the exported tensors and record, the
    resumed run's policies and record."""
    if command == "eval":
        got = json.loads(out.replace(str(d), "{run}"))
        return {k: v for k, v in got.items() if k != "reused_from_training"}
    if command == "graph":
        return json.loads(out.replace(str(d), "{run}"))
    if command == "resume":
        return fingerprint(d)
    import torch

    got = {}
    for p in sorted((d / layout.EXPORT).rglob("*")):
        rel = str(p.relative_to(d))
        if p.suffix == ".pt":
            got[rel] = {k: v.tolist() for k, v in torch.jit.load(p).state_dict().items()}
        elif p.suffix == ".json":
            doc = json.loads(p.read_text().replace(str(d), "{run}"))
            got[rel] = {k: v for k, v in doc.items() if k != "versions"}
        elif p.is_file():
            got[rel] = _sha(p)
    return got


OUTCOMES: list[tuple[str, str]] = []
"""Every case's (outcome, what) in this session (written out by DIRL_HARNESS_REPORT)."""
OK = ("refused", "harmless")


def check_case(
    r: MethodRuns, command: str, kind: str, target: str | None, tmp: Path, run_cli
) -> tuple[str, str]:
    """One case's (outcome, what): "refused" (exit 1, one line) or "harmless" (exit 0, the
    undamaged result); else "traceback", "wrong result" (exit 0 with another result, or
    where the undamaged run is refused), "outside changed" or "not a one-line error"."""
    want = _undamaged(r, command, tmp, run_cli)
    case = tmp / f"case-{abs(hash((kind, target, command)))}"
    code, result, err, changed = _run(r, command, case, kind, target, run_cli)
    if changed:
        outcome = "outside changed"
    elif code is None or "Traceback" in err:
        outcome = "traceback"
    elif code == 0 and want[0] == 0 and result == want[1]:
        outcome = "harmless"
    elif code == 0:
        outcome = "wrong result"
    elif (
        code == 1
        and err.startswith("error: ")
        and (err.count("\n") == 1 or err.rstrip().endswith("^"))
    ):
        outcome = "refused"
    else:
        outcome = "not a one-line error"
    what = f"{r.method} {command} {kind} {target}: exit {code}: {err.strip()[:300]}"
    OUTCOMES.append((outcome, what))
    return outcome, what


@pytest.fixture(scope="module", autouse=True)
def report():
    """With DIRL_HARNESS_REPORT=FILE, the counts of every outcome and the cases that were
    not refused or harmless, as JSON."""
    yield
    path = os.environ.get("DIRL_HARNESS_REPORT")
    if path:
        counts: dict[str, int] = {}
        for outcome, _ in OUTCOMES:
            counts[outcome] = counts.get(outcome, 0) + 1
        bad = [what for outcome, what in OUTCOMES if outcome not in OK]
        doc = {"cases": len(OUTCOMES), "counts": counts, "bad": bad}
        Path(path).write_text(json.dumps(doc, indent=1))


@pytest.fixture
def harness(runs, tmp_path, capsys):
    def run_cli(*args):
        return cli(capsys, *args)

    def case(method: str, command: str, kind: str, every: bool = False) -> list[str]:
        """Every target's case; the ones neither refused nor harmless."""
        r = runs(method)
        outcomes = [
            check_case(r, command, kind, t, tmp_path / f"{i}", run_cli)
            for i, t in enumerate(targets(r, kind, command, every))
        ]
        return [what for outcome, what in outcomes if outcome not in OK]

    return case


FAST = ("truncate", "symlink out", "fifo", "tensor nan", "manifest method",
        "task.yaml spec, rehashed")  # fmt: skip


@pytest.mark.parametrize("command", list(COMMANDS))
@pytest.mark.parametrize("kind", FAST)
@pytest.mark.parametrize("method", NAMES)
def test_a_damaged_run_is_refused_or_unchanged(harness, method, kind, command):
    assert harness(method, command, kind) == []


def test_the_grid_has_twenty_kinds_over_every_method():
    from dirl_cli.core.registry import METHODS

    assert len(KINDS) >= 20 and sorted(NAMES) == sorted(METHODS) and len(NAMES) >= 7


@pytest.mark.slow
@pytest.mark.parametrize("command", list(COMMANDS))
@pytest.mark.parametrize("kind", list(KINDS))
@pytest.mark.parametrize("method", NAMES)
def test_every_damage_of_every_file_is_refused_or_unchanged(harness, method, kind, command):
    assert harness(method, command, kind, every=True) == []
