"""The edge store (dirl_cli/store/): same results warm or cold, partial reuse, damaged
and foreign records, the lock per key across processes, `dirl store ls/du/gc`, and every
method other than DiRL untouched by a store."""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from dirl_cli import store as store_mod
from dirl_cli.core.registry import METHODS
from dirl_cli.lifecycle.train import override, train
from dirl_cli.run.checkpoint import read_manifest
from dirl_cli.store import EdgeStore
from dirl_cli.store import locks as locks_mod
from dirl_cli.task.config import load_task
from tests.conftest import ROOT, cli

SPECS = ROOT / "specs"
BUDGET = 1200  # episodes per edge: every edge here is solved or plateaus well within it


def tiny(task_file: Path, budget: int = BUDGET, seed: int = 0):
    return override(load_task(task_file), episodes_per_edge=budget, seed=seed)


def run_files(run_dir: Path) -> dict[str, str]:
    """sha256 of every edge policy, states and log file of a run."""
    return {
        str(p.relative_to(run_dir)): hashlib.sha256(p.read_bytes()).hexdigest()
        for folder in ("edges", "states", "logs")
        for p in sorted((run_dir / folder).glob("*"))
    }


def result(run_dir: Path) -> tuple:
    """What a run learned: path, per-edge estimates and steps, the judged curve row."""
    m = read_manifest(run_dir)
    edges = {
        k: (r.successes, r.episodes, r.env_steps, r.start_path, r.store_key)
        for k, r in m.edges.items()
    }
    row = json.loads((run_dir / "curve.jsonl").read_text().splitlines()[0])
    return m.path, edges, m.total_env_steps, row["success"], row["stage_reached"]


def warnings_of(store: EdgeStore) -> list[str]:
    seen: list[str] = []
    store.warn = seen.append
    return seen


# ------------------------------------------------------------------ same results


def test_warm_run_is_bit_identical_to_the_cold_run(tmp_path):
    task = tiny(SPECS / "rooms9" / "phi2.yaml")
    store = EdgeStore(tmp_path / "store")
    cold = train(task, tmp_path / "cold", store=store)
    warm = train(task, tmp_path / "warm", store=store)
    assert run_files(tmp_path / "cold") == run_files(tmp_path / "warm")
    assert result(tmp_path / "cold") == result(tmp_path / "warm")
    assert cold.trained_env_steps == cold.total_env_steps > 0
    assert warm.trained_env_steps == 0 and warm.total_env_steps == cold.total_env_steps
    for k, rec in warm.edges.items():
        assert rec.reused_env_steps == rec.env_steps == cold.edges[k].env_steps
        assert rec.store_key == cold.edges[k].store_key and store.has(rec.store_key)
    row = json.loads((tmp_path / "warm" / "curve.jsonl").read_text())
    assert row["trained_env_steps"] == 0 and row["reused_edges"] == len(warm.edges)
    assert "reused_edges" not in json.loads((tmp_path / "cold" / "curve.jsonl").read_text())
    # a store changes nothing: the same run without one
    train(task, tmp_path / "none")
    assert run_files(tmp_path / "none") == run_files(tmp_path / "cold")
    assert result(tmp_path / "none") == result(tmp_path / "cold")
    # the warm run is a normal run: eval, resume (a no-op) and its checks need no store
    shutil.rmtree(tmp_path / "store")
    code, _out, err = cli_run(["eval", tmp_path / "warm", "--episodes", "20"])
    assert code == 0, err
    assert train(run_dir=tmp_path / "warm", resume=True).path == warm.path


def cli_run(args):
    proc = subprocess.run(
        [sys.executable, "-m", "dirl_cli", *map(str, args)],
        capture_output=True, text=True, cwd=ROOT, timeout=300,
    )  # fmt: skip
    return proc.returncode, proc.stdout, proc.stderr


def test_16_rooms_phi1_to_phi5_in_sequence_reuse_every_shared_edge(tmp_path):
    """The issue's sequence on the shipped tasks (small budget): phi1..phi5 trained in order
    with one store; phi5 then equals its cold run bit for bit, and the sequence trains
    about what phi5 alone does (the full-budget figures: benchmarks/store_sequence.py)."""
    store = EdgeStore(tmp_path / "store")
    trained = []
    for i in range(1, 6):
        m = train(tiny(SPECS / "rooms16-open" / f"phi{i}.yaml"), tmp_path / f"seq{i}", store=store)
        trained.append(m.trained_env_steps)
    cold = train(tiny(SPECS / "rooms16-open" / "phi5.yaml"), tmp_path / "cold5")
    assert run_files(tmp_path / "seq5") == run_files(tmp_path / "cold5")
    assert result(tmp_path / "seq5") == result(tmp_path / "cold5")
    assert sum(trained) <= 1.1 * cold.total_env_steps
    assert trained[0] > 0 and trained[4] < cold.total_env_steps  # phi5 reused phi1..phi4's


def test_partial_reuse_equals_the_cold_run(tmp_path, capsys):
    """phi3 after phi2 (its first segments) reuses those edges and trains the rest: the
    run equals phi3's cold run; `dirl store ls` says where each edge starts."""
    store = EdgeStore(tmp_path / "store")
    train(tiny(SPECS / "rooms9" / "phi2.yaml"), tmp_path / "phi2", store=store)
    part = train(tiny(SPECS / "rooms9" / "phi3.yaml"), tmp_path / "warm", store=store)
    train(tiny(SPECS / "rooms9" / "phi3.yaml"), tmp_path / "cold")
    assert run_files(tmp_path / "warm") == run_files(tmp_path / "cold")
    assert result(tmp_path / "warm") == result(tmp_path / "cold")
    reused = [k for k, r in part.edges.items() if r.reused_env_steps]
    assert reused and len(reused) < len(part.edges)
    assert part.trained_env_steps == part.total_env_steps - sum(
        part.edges[k].reused_env_steps for k in reused
    )
    code, out, _err = cli(capsys, "store", "ls", "--store", tmp_path / "store")
    lines = out.splitlines()
    first = [x for x in lines if "from the initial states" in x]
    later = [x for x in lines if "  after reach(" in x]
    assert code == 0 and first and later and len(first) + len(later) == len(lines)


def test_a_changed_setting_or_seed_is_another_edge(tmp_path):
    store = EdgeStore(tmp_path / "store")
    base = tiny(SPECS / "rooms9" / "phi1.yaml")
    a = train(base, tmp_path / "a", store=store)
    other_seed = train(override(base, seed=1), tmp_path / "b", store=store)
    ars = dataclasses.replace(base.learner, top=14)
    other_ars = train(dataclasses.replace(base, learner=ars), tmp_path / "c", store=store)
    est = dataclasses.replace(base.train, estimate_episodes=400)
    other_est = train(dataclasses.replace(base, train=est), tmp_path / "d", store=store)
    for m in (other_seed, other_ars, other_est):
        assert m.trained_env_steps == m.total_env_steps  # nothing reused
        assert {r.store_key for r in m.edges.values()}.isdisjoint(
            r.store_key for r in a.edges.values()
        )


def test_edge_retries_is_not_in_a_first_attempts_key(tmp_path):
    """`edge_retries` only decides whether to retry (a retry's key has its attempt and
    budget): a task that differs in it alone trains the same first attempts and reuses them."""
    from dirl_cli.methods.edges import TRAIN_SETTINGS

    assert "edge_retries" not in TRAIN_SETTINGS
    base = tiny(SPECS / "rooms9" / "phi1.yaml")
    no_retry = dataclasses.replace(base, train=dataclasses.replace(base.train, edge_retries=0))
    train(no_retry, tmp_path / "cold")
    store = EdgeStore(tmp_path / "store")
    a = train(base, tmp_path / "a", store=store)
    assert run_files(tmp_path / "a") == run_files(tmp_path / "cold")
    b = train(no_retry, tmp_path / "b", store=store)
    assert b.trained_env_steps == 0 and b.total_env_steps == a.total_env_steps


def test_resume_uses_the_runs_own_edges_then_the_store(tmp_path):
    from tests.conftest import StopAfter

    task = tiny(SPECS / "rooms9" / "phi2.yaml")
    store = EdgeStore(tmp_path / "store")
    train(task, tmp_path / "cold", store=store)
    with pytest.raises(KeyboardInterrupt):  # stopped after its first edge (no store)
        train(task, tmp_path / "part", callback=StopAfter(1, "on_edge_end"))
    first = read_manifest(tmp_path / "part").edges
    m = train(run_dir=tmp_path / "part", resume=True, store=store)
    own = [k for k in first]
    assert all(not m.edges[k].reused_env_steps for k in own)  # the run's own edge first
    assert any(r.reused_env_steps for k, r in m.edges.items() if k not in own)
    assert run_files(tmp_path / "part") == run_files(tmp_path / "cold")
    assert result(tmp_path / "part") == result(tmp_path / "cold")


def test_workers_use_the_store(tmp_path):
    task = tiny(SPECS / "rooms9" / "phi2.yaml")
    store = EdgeStore(tmp_path / "store")
    cold = train(task, tmp_path / "cold", store=store, workers=2)
    warm = train(task, tmp_path / "warm", store=store, workers=2)
    assert run_files(tmp_path / "cold") == run_files(tmp_path / "warm")
    assert cold.trained_env_steps == cold.total_env_steps and warm.trained_env_steps == 0
    assert len(list(store.records())) == len(cold.edges)


# ------------------------------------------------------------------ keys


def fetch_keys(task_file: Path, n: int) -> list[str]:
    """The keys of the first ``n`` edges of the task's only path, from the start."""
    from dirl_cli.methods.edges import edge_key
    from dirl_cli.store import digest, world_identity
    from dirl_cli.task.bind import bind_task

    b = bind_task(load_task(task_file))
    world = digest(world_identity(b.task.env, "restore"))
    streams = digest(world_identity(b.task.env, "restore", streams=True))
    keys, u = [], b.graph.initial
    for _ in range(n):
        (e,) = b.graph.outgoing(u)
        keys.append(edge_key(b, e, keys, world, None, streams))
        u = e.dst
    return [k.key for k in keys]


def test_fetch_pick_and_place_tasks_share_their_first_three_edges():
    a = fetch_keys(SPECS / "fetch" / "pick-and-place.yaml", 4)
    b = fetch_keys(SPECS / "fetch" / "pick-and-place-static.yaml", 4)
    assert a[:3] == b[:3] and a[3] != b[3]


def test_the_key_depends_on_the_world_and_the_code_it_loads(tmp_path):
    from dirl_cli.store import digest, world_identity
    from dirl_cli.task.config import load_env_file

    env9 = load_env_file(ROOT / "envs" / "rooms9.yaml")
    renamed = dataclasses.replace(env9, name="my-rooms")
    moved = dataclasses.replace(env9, start_room=(1, 1))
    assert digest(world_identity(env9, "restore")) == digest(world_identity(renamed, "restore"))
    assert digest(world_identity(env9, "restore")) != digest(world_identity(moved, "restore"))
    assert digest(world_identity(env9, "restore")) != digest(world_identity(env9, "replay"))
    # the streams do not depend on how states are saved (rooms: stream world = key world)
    assert digest(world_identity(env9, "replay", streams=True)) == digest(
        world_identity(env9, "restore")
    )
    mod = tmp_path / "storekeymod.py"
    mod.write_text("X = 1\n")
    sys.path.insert(0, str(tmp_path))
    try:
        before = store_mod.code_digest(["storekeymod"])
        mod.write_text("X = 2\n")
        assert store_mod.code_digest(["storekeymod"]) != before
    finally:
        sys.path.remove(str(tmp_path))


# ------------------------------------------------------------------ damaged records


def _one_record(store: EdgeStore) -> Path:
    return next(iter(store.records()))


def _truncate(d: Path, outside: Path) -> None:
    p = d / "policy.safetensors"
    p.write_bytes(p.read_bytes()[:50])


def _flip(d: Path, outside: Path) -> None:
    p = d / "states.npy"
    raw = bytearray(p.read_bytes())
    raw[-3] ^= 0xFF
    p.write_bytes(bytes(raw))


def _rehashed_nan(d: Path, outside: Path) -> None:
    """NaN weights with the record's hashes fixed up: only the content check catches it."""
    import numpy as np
    from safetensors.numpy import load, save

    p = d / "policy.safetensors"
    t = load(p.read_bytes())
    t["layers.0.weight"] = np.full_like(t["layers.0.weight"], np.nan)
    p.write_bytes(save(t))
    rec = json.loads((d / "record.json").read_text())
    rec["files"]["policy.safetensors"] = hashlib.sha256(p.read_bytes()).hexdigest()
    (d / "record.json").write_text(json.dumps(rec))


def _foreign(d: Path, outside: Path) -> None:
    """Another edge's record under this one's name."""
    other = next(q for q in d.parent.parent.glob("*/*") if q.is_dir() and q.name != d.name)
    shutil.rmtree(d)
    shutil.copytree(other, d)


def _symlink_out(d: Path, outside: Path) -> None:
    target = outside / "states.npy"
    shutil.copy(d / "states.npy", target)
    (d / "states.npy").unlink()
    (d / "states.npy").symlink_to(target)


def _dir_symlink(d: Path, outside: Path) -> None:
    shutil.copytree(d, outside / "rec")
    shutil.rmtree(d)
    d.symlink_to(outside / "rec", target_is_directory=True)


def _garbage_json(d: Path, outside: Path) -> None:
    (d / "record.json").write_text("[" * 100_000)


def _forged(d: Path, outside: Path) -> None:
    """Another edge's policy, states and log under this key, every hash and count made
    consistent: only the check of the states against this edge's target catches it."""
    other = next(q for q in d.parent.parent.glob("*/*") if q.is_dir() and q.name != d.name)
    mine, theirs = (json.loads((x / "record.json").read_text()) for x in (d, other))
    for name in store_mod.FILES:
        shutil.copy(other / name, d / name)
    for k in ("successes", "reached_states", "iterations", "train_env_steps",
              "estimate_env_steps", "files", "architecture", "stop"):  # fmt: skip
        mine[k] = theirs[k]
    (d / "record.json").write_text(json.dumps(mine))


def _self_symlink(d: Path, outside: Path) -> None:
    """A record folder that is a symlink to itself (every resolve of it loops)."""
    shutil.rmtree(d)
    d.symlink_to(d.name)


def _huge_record(d: Path, outside: Path) -> None:
    """A 30 MB string in record.json: refused by the file's size, before it is read."""
    rec = json.loads((d / "record.json").read_text())
    rec["about"]["world"] = "x" * (30 << 20)
    (d / "record.json").write_text(json.dumps(rec))


def _huge_policy(d: Path, outside: Path) -> None:
    """policy.safetensors grown to 3 GiB (sparse): refused by its size, never hashed."""
    with open(d / "policy.safetensors", "r+b") as f:
        f.truncate(3 << 30)


def _many_states(d: Path, outside: Path) -> None:
    """states.npy whose header says 10^8 rows (1.6 GB, sparse), rehashed as if consistent:
    its header is checked against the record's row count before a byte of data is read."""
    import numpy as np

    p = d / "states.npy"
    header = {"descr": "<f8", "fortran_order": False, "shape": (10**8, 2)}
    with open(p, "wb") as f:
        np.lib.format.write_array_header_1_0(f, header)
        f.truncate(f.tell() + 16 * 10**8)


def _edit_record(**change):
    def edit(d: Path, outside: Path) -> None:
        rec = json.loads((d / "record.json").read_text())
        for k, f in change.items():
            rec[k] = f(rec[k])
        (d / "record.json").write_text(json.dumps(rec))

    return edit


DAMAGE = {
    "forged": _forged,
    "huge-steps": _edit_record(train_env_steps=lambda v: 2**80),
    "huge-estimate-steps": _edit_record(estimate_env_steps=lambda v: v * 1000),
    "too-many-iterations": _edit_record(iterations=lambda v: 10**9),
    "states-not-successes": _edit_record(successes=lambda v: v - 1),
    "negative-wall": _edit_record(wall_s=lambda v: -1.0),
    "ansi-stop": _edit_record(stop=lambda v: "ok\n\x1b[31mfake: done: success 1.000\x1b[0m"),
    "truncated": _truncate,
    "flipped": _flip,
    "rehashed-nan": _rehashed_nan,
    "foreign": _foreign,
    "symlink-file": _symlink_out,
    "symlink-dir": _dir_symlink,
    "self-symlink-dir": _self_symlink,
    "huge-record-json": _huge_record,
    "huge-policy": _huge_policy,
    "many-states": _many_states,
    "deep-json": _garbage_json,
}


@pytest.fixture(scope="module")
def trained_store(tmp_path_factory):
    base = tmp_path_factory.mktemp("storebase")
    task = tiny(SPECS / "rooms9" / "phi2.yaml")
    train(task, base / "cold", store=EdgeStore(base / "store"))
    return base


@pytest.mark.parametrize("kind", sorted(DAMAGE))
def test_a_damaged_record_is_refused_with_a_warning_and_retrained(kind, tmp_path, trained_store):
    shutil.copytree(trained_store / "store", tmp_path / "store", symlinks=True)
    outside = tmp_path / "outside"
    outside.mkdir()
    store = EdgeStore(tmp_path / "store")
    said = warnings_of(store)
    d = sorted(store.records())[0]
    DAMAGE[kind](d, outside)
    before_outside = sorted(p.name for p in outside.rglob("*"))
    m = train(tiny(SPECS / "rooms9" / "phi2.yaml"), tmp_path / "run", store=store)
    assert len(said) == 1 and d.name[:12] in said[0] and "retrained" in said[0]
    assert "\n" not in said[0] and "Traceback" not in said[0]
    assert run_files(tmp_path / "run") == run_files(trained_store / "cold")
    rec = next(r for r in m.edges.values() if r.store_key == d.name)
    assert rec.reused_env_steps == 0  # trained again
    assert not d.is_symlink() and store.get(_KEYS[d.name], None) is not None  # replaced
    assert sorted(p.name for p in outside.rglob("*")) == before_outside  # nothing outside


def test_a_symlinked_shard_is_never_read_or_written_through(tmp_path, trained_store):
    shutil.copytree(trained_store / "store", tmp_path / "store", symlinks=True)
    store = EdgeStore(tmp_path / "store")
    said = warnings_of(store)
    shard = sorted(store.records())[0].parent
    outside = tmp_path / "outside"
    shutil.copytree(shard, outside / shard.name)
    shutil.rmtree(shard)
    shard.symlink_to(outside / shard.name, target_is_directory=True)
    before = sorted((str(p), p.stat().st_mtime_ns) for p in outside.rglob("*"))
    train(tiny(SPECS / "rooms9" / "phi2.yaml"), tmp_path / "run", store=store)
    assert run_files(tmp_path / "run") == run_files(trained_store / "cold")
    assert sorted((str(p), p.stat().st_mtime_ns) for p in outside.rglob("*")) == before
    mine = [w for w in said if str(shard) in w]
    assert len(mine) == 1 and "symlink" in mine[0] and "\n" not in mine[0]


def test_lock_entries_that_are_not_files_are_replaced_and_gc_removes_them(
    tmp_path, trained_store, capsys
):
    shutil.copytree(trained_store / "store", tmp_path / "store", symlinks=True)
    store = EdgeStore(tmp_path / "store")
    said = warnings_of(store)
    d1, d2 = sorted(store.records())[:2]
    planted = tmp_path / "planted.lock"
    for d in (d1, d2):
        store.lock_path(d.name).unlink(missing_ok=True)
    store.lock_path(d1.name).symlink_to(planted)
    store.lock_path(d2.name).mkdir()
    with store.lock(d1.name), store.lock(d2.name):
        assert store_mod.lock_is_held(store.lock_path(d1.name))
        assert store.lock_path(d2.name).is_file()
    assert not planted.exists() and len(said) == 2 and all("replaced" in w for w in said)
    store.lock_path(d1.name).unlink()
    store.lock_path(d1.name).symlink_to(planted)
    store.lock_path(d2.name).unlink()
    store.lock_path(d2.name).mkdir()
    code, out, err = cli(capsys, "store", "gc", "--store", tmp_path / "store")
    assert code == 0 and "2 stale locks" in out, err
    assert not os.path.lexists(store.lock_path(d1.name)) and not planted.exists()
    assert not os.path.lexists(store.lock_path(d2.name))


@pytest.mark.parametrize("where", ["record.json", "states.npy"])
def test_a_fifo_in_a_record_is_refused_never_read(where, tmp_path, trained_store):
    """`dirl store ls/du/gc` and a reader check with lstat before opening: a FIFO where a
    file belongs is damage, never a hang."""
    shutil.copytree(trained_store / "store", tmp_path / "store", symlinks=True)
    d = sorted(EdgeStore(tmp_path / "store").records())[0]
    (d / where).unlink()
    os.mkfifo(d / where)
    for cmd in ("ls", "du", "gc"):
        proc = subprocess.run(
            [sys.executable, "-m", "dirl_cli", "store", cmd, "--store", str(tmp_path / "store")],
            capture_output=True, text=True, cwd=ROOT, timeout=60,
        )  # fmt: skip
        assert proc.returncode == 0, proc.stderr
        if cmd == "ls":
            assert f"{d.name[:12]}  damaged" in proc.stdout
    assert not os.path.lexists(d)  # gc removed the damaged record


@pytest.mark.parametrize("kind", ["huge-policy", "many-states", "huge-record-json"])
def test_oversized_record_files_are_refused_before_they_are_read(
    kind, tmp_path, trained_store, monkeypatch
):
    """Sizes and headers before content: the refusal reads no data byte of the oversized
    file (never hashed, never loaded) and stays far below 1 GiB."""
    import tracemalloc

    from dirl_cli.run import checkpoint as ck

    shutil.copytree(trained_store / "store", tmp_path / "store", symlinks=True)
    store = EdgeStore(tmp_path / "store")
    said = warnings_of(store)
    d = sorted(store.records())[0]
    DAMAGE[kind](d, tmp_path)
    big = {"huge-policy": "policy.safetensors", "many-states": "states.npy"}.get(kind)
    touched: list[str] = []
    real_sha = ck.sha256
    monkeypatch.setattr(ck, "sha256", lambda p: touched.append(Path(p).name) or real_sha(p))
    tracemalloc.start()
    t0 = time.monotonic()
    got = store.get(_KEYS[d.name], None)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert got is None and len(said) == 1 and "\n" not in said[0], said
    assert big not in touched and time.monotonic() - t0 < 10
    assert peak < 64 << 20, peak


def test_a_hard_linked_lock_is_never_written(tmp_path, trained_store):
    """A `<key>.lock` hard-linked to a file elsewhere: the link is replaced by a lock of its
    own (one warning); the other file keeps its content."""
    shutil.copytree(trained_store / "store", tmp_path / "store", symlinks=True)
    store = EdgeStore(tmp_path / "store")
    said = warnings_of(store)
    d = sorted(store.records())[0]
    outside = tmp_path / "precious.txt"
    outside.write_text("keep me\n")
    lock = store.lock_path(d.name)
    lock.unlink(missing_ok=True)
    os.link(outside, lock)
    with store.lock(d.name):
        assert store_mod.lock_is_held(lock) and os.stat(lock).st_nlink == 1
    assert outside.read_text() == "keep me\n"
    assert len(said) == 1 and "hard link" in said[0] and "replaced" in said[0], said
    m = train(tiny(SPECS / "rooms9" / "phi2.yaml"), tmp_path / "run", store=store)
    assert m.status == "complete" and outside.read_text() == "keep me\n"


def test_a_self_linked_record_folder_is_listed_damaged_and_gc_removes_it(
    tmp_path, trained_store, capsys
):
    shutil.copytree(trained_store / "store", tmp_path / "store", symlinks=True)
    d = sorted(EdgeStore(tmp_path / "store").records())[0]
    _self_symlink(d, tmp_path)
    code, out, err = cli(capsys, "store", "ls", "--store", tmp_path / "store")
    assert code == 0 and f"{d.name[:12]}  damaged" in out, (out, err)
    code, out, err = cli(capsys, "store", "gc", "--store", tmp_path / "store")
    assert code == 0 and not os.path.lexists(d), (out, err)


def test_a_record_whose_inputs_name_no_known_learner_is_listed_damaged(tmp_path, trained_store):
    """The record's policy class is the one its learner declares: a record re-keyed so that
    its inputs (hashing to its name) name a learner this dirl lacks is damaged, not read."""
    shutil.copytree(trained_store / "store", tmp_path / "store", symlinks=True)
    store = EdgeStore(tmp_path / "store")
    d = sorted(store.records())[0]
    rec = json.loads((d / "record.json").read_text())
    rec["inputs"]["learner"]["name"] = "no-such-learner"
    rec["key"] = store_mod.digest(rec["inputs"])
    (d / "record.json").write_text(json.dumps(rec))
    new = store.record_dir(rec["key"])
    new.parent.mkdir(exist_ok=True)
    d.rename(new)
    (listed,) = [x for x in store_mod.list_records(store) if x.path == new]
    assert listed.data is None and "no learner of this dirl ('no-such-learner')" in listed.problem


def test_a_fifo_marker_is_one_error_line(tmp_path, capsys):
    (tmp_path / "S").mkdir()
    os.mkfifo(tmp_path / "S" / store_mod.MARKER)
    code, _out, err = cli(capsys, "store", "ls", "--store", tmp_path / "S")
    assert code == 1 and "not a regular file" in err and len(err.strip().splitlines()) == 1


def test_text_from_a_record_reaches_the_terminal_sanitized(tmp_path, trained_store, capsys):
    shutil.copytree(trained_store / "store", tmp_path / "store", symlinks=True)
    d = sorted(EdgeStore(tmp_path / "store").records())[0]
    rec = json.loads((d / "record.json").read_text())  # `about` is not hashed: anyone edits it
    rec["about"]["world"] = "\x1b[2J\x1b[31mPWNED\x1b]0;title\x07\nfake line"
    (d / "record.json").write_text(json.dumps(rec))
    code, out, err = cli(capsys, "store", "ls", "--store", tmp_path / "store")
    assert code == 0, err
    assert "\x1b" not in out and "\x07" not in out and "PWNED" in out
    assert len(out.strip().splitlines()) == len(list(EdgeStore(tmp_path / "store").records()))


_KEYS: dict = {}  # key name -> EdgeKey, of every key a store was asked for


@pytest.fixture(autouse=True)
def _collect_keys(monkeypatch):
    """Remember every key a store is asked for (to read a record back by its name)."""
    real = EdgeStore.get

    def get(self, key, sim):
        _KEYS[key.key] = key
        return real(self, key, sim)

    monkeypatch.setattr(EdgeStore, "get", get)


def test_a_damaged_record_in_dirl_train_is_one_warning_line(tmp_path, trained_store):
    shutil.copytree(trained_store / "store", tmp_path / "store")
    d = sorted(EdgeStore(tmp_path / "store").records())[0]
    _truncate(d, tmp_path)
    code, out, err = cli_run(
        ["train", SPECS / "rooms9" / "phi2.yaml", "--episodes-per-edge", BUDGET,
         "--out", tmp_path / "run", "--store", tmp_path / "store"]
    )  # fmt: skip
    assert code == 0, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("warning: edge store: ") and d.name in lines[0]
    assert "reused from the edge store" in out and "trained by this run" in out


# ------------------------------------------------------------------ the lock


def test_two_dirl_train_processes_on_a_fresh_store_train_each_edge_once(tmp_path):
    """Both start before either wrote a record: the second finds a folder holding only a
    lock (and the marker, written first), never "not an edge store"."""
    task = SPECS / "rooms9" / "phi2.yaml"
    procs = [
        subprocess.Popen(
            [
                *(sys.executable, "-m", "dirl_cli", "train", str(task)),
                *("--episodes-per-edge", str(BUDGET), "--out", str(tmp_path / f"run{i}")),
                *("--store", str(tmp_path / "store")),
            ],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(2)
    ]
    outs = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), outs
    got = [read_manifest(tmp_path / f"run{i}") for i in range(2)]
    train(tiny(task), tmp_path / "cold")
    cold = read_manifest(tmp_path / "cold").total_env_steps
    assert got[0].total_env_steps == got[1].total_env_steps == cold
    assert got[0].trained_env_steps + got[1].trained_env_steps == cold  # each edge once
    assert (
        run_files(tmp_path / "run0") == run_files(tmp_path / "run1") == run_files(tmp_path / "cold")
    )


def test_a_store_interrupted_in_its_first_edge_stays_usable(tmp_path, capsys):
    """Ctrl-C while the first edge of a fresh store trains: its marker is there already (it
    is written before any lock); and a folder holding only dirl's lock and temporary files
    without a marker (what an older dirl left) is adopted, by `dirl train` and `dirl store`."""
    from tests.conftest import StopAfter

    task = tiny(SPECS / "rooms9" / "phi2.yaml")
    with pytest.raises(KeyboardInterrupt):
        train(task, tmp_path / "cut", store=EdgeStore(tmp_path / "S"),
              callback=StopAfter(1, "on_iteration"))  # fmt: skip
    assert (tmp_path / "S" / store_mod.MARKER).is_file()
    assert not list(EdgeStore(tmp_path / "S").records())
    old = tmp_path / "old"  # a lock and a dead writer's temporary folder, no marker
    (old / "fd").mkdir(parents=True)
    (old / "fd" / ("fd" + "5" * 62 + ".lock")).write_text("123\n")
    (old / "fd" / (".tmp-" + "fd" + "5" * 62 + "-x1")).mkdir()
    for root in (tmp_path / "S", old):
        code, out, err = cli(capsys, "store", "ls", "--store", root)
        assert code == 0 and "no records" in out, err
        code, out, err = cli(capsys, "train", SPECS / "rooms9" / "phi2.yaml", "--episodes-per-edge",
                             BUDGET, "--out", tmp_path / f"after-{root.name}", "--store", root)  # fmt: skip
        assert code == 0, err
        assert (root / store_mod.MARKER).is_file() and len(list(EdgeStore(root).records())) == 2
        code, out, err = cli(capsys, "store", "ls", "--store", root)
        assert code == 0 and len(out.strip().splitlines()) == 2, err


def test_file_locks_without_fcntl_wait_and_take_over_stale_ones(tmp_path, monkeypatch):
    monkeypatch.setattr(locks_mod, "fcntl", None)
    store = EdgeStore(tmp_path / "store")
    key = "ab" * 32
    order: list[str] = []
    with store.lock(key):
        t = threading.Thread(target=lambda: _hold(store, key, order))
        t.start()
        time.sleep(0.5)
        order.append("first done")
    t.join(10)
    assert order == ["first done", "second"]
    assert not store.lock_path(key).exists()
    # a crashed holder's lock file, untouched for longer than the stale limit
    store.lock_path(key).write_text("12345\n")
    old = time.time() - store_mod.STALE_S - 5
    os.utime(store.lock_path(key), (old, old))
    t0 = time.perf_counter()
    with store.lock(key):
        pass
    assert time.perf_counter() - t0 < 5


def _hold(store, key, order):
    with store.lock(key):
        order.append("second")


@pytest.mark.parametrize("no_fcntl", [False, True])
def test_a_process_waiting_on_anothers_lock_says_so(no_fcntl, tmp_path, monkeypatch):
    if no_fcntl:
        monkeypatch.setattr(locks_mod, "fcntl", None)
    store = EdgeStore(tmp_path / "store")
    key = "ab" * 32
    said: list = []
    with store.lock(key, said.append):
        assert said == []  # free: taken at once, nothing said
        other = EdgeStore(tmp_path / "store")
        t = threading.Thread(target=lambda: other.lock(key, said.append).__enter__())
        t.start()
        deadline = time.monotonic() + 10
        while not said and time.monotonic() < deadline:
            time.sleep(0.05)
        assert said == [None if no_fcntl else os.getpid()]  # the holder's pid
    t.join(timeout=10)
    assert not t.is_alive()


def test_waiting_for_an_edge_prints_a_line_not_training(tmp_path, monkeypatch):
    from dirl_cli.methods import edges as edges_mod

    store = EdgeStore(tmp_path / "store")
    notes: list = []
    store.note = notes.append
    real = store.lock

    @contextlib.contextmanager
    def held(key, waiting=None):
        waiting(4242)  # as when another process holds the key's lock
        with real(key):
            yield

    monkeypatch.setattr(store, "lock", held)
    monkeypatch.setattr(edges_mod.EdgeStore, "put", lambda *a, **k: True)
    train(tiny(SPECS / "rooms9" / "phi1.yaml"), tmp_path / "run", store=store)
    assert notes and all(n.startswith("waiting for edge u") and "pid 4242" in n for n in notes)


# ------------------------------------------------------------------ ls, du, gc


def test_store_ls_du_gc(tmp_path, trained_store, capsys):
    shutil.copytree(trained_store / "store", tmp_path / "store")
    s = tmp_path / "store"
    records = sorted(EdgeStore(s).records())
    code, out, _err = cli(capsys, "store", "ls", "--store", s)
    assert code == 0 and len(out.splitlines()) == len(records) == 2
    assert all("rooms9" in line and "ars" in line and "seed 0" in line for line in out.splitlines())
    assert "reach(2, 0)" in out and "/500)" in out and "env steps" in out
    code, out, _err = cli(capsys, "store", "du", "--store", s)
    assert code == 0 and "2 records" in out
    # leftovers of a writer that died, a damaged record, a stale lock
    tmp = s / records[0].name[:2] / f".tmp-{records[0].name}-dead"
    tmp.mkdir()
    (tmp / "policy.safetensors").write_bytes(b"x")
    old = time.time() - store_mod.TEMP_GRACE_S - 10
    os.utime(tmp, (old, old))
    _flip(records[1], tmp_path)
    EdgeStore(s).lock_path(records[0].name).write_text("1\n")
    code, out, _err = cli(capsys, "store", "gc", "--store", s, "--dry-run")
    assert code == 0 and "would remove 0 unused and 1 damaged" in out and tmp.exists()
    code, out, _err = cli(capsys, "store", "gc", "--store", s)
    assert code == 0 and "removed 0 unused and 1 damaged record, 1 temporary folder" in out
    assert not tmp.exists() and not records[1].exists() and records[0].exists()
    assert not list(s.glob("*/*.lock"))
    code, _out, _err = cli(capsys, "store", "gc", "--store", s, "--older-than", "0s")
    assert code == 0 and not records[0].exists()
    code, out, _err = cli(capsys, "store", "ls", "--store", s)
    assert code == 0 and "no records" in out


@pytest.mark.parametrize(
    "args, message",
    [
        (["store", "gc", "--older-than", "3 fortnights"], "not a duration"),
        (["store", "ls", "--store", "{tmp}/missing"], "no such edge store"),
        (["store", "du", "--store", "{tmp}/file"], "not a folder"),
        (["store", "gc", "--store", "{tmp}/folder"], "not an edge store"),
        (["train", str(SPECS / "rooms9" / "phi1.yaml"), "--store", "{tmp}/x", "--no-store"],
         "exclude each other"),
        (["train", str(SPECS / "rooms9" / "phi1.yaml"), "--store", "{tmp}/folder"],
         "not an edge store"),
        (["train", str(SPECS / "rooms9" / "phi1.yaml"), "--store", "{tmp}/file/sub",
          "--out", "{tmp}/run"], "cannot be used as an edge store"),
        (["train", str(SPECS / "rooms9" / "phi1.yaml"), "--store", "{tmp}/newer",
          "--out", "{tmp}/run"], "format 'dirl-edge/99'"),
        (["store", "ls", "--store", "{tmp}/garbled"], "damaged"),
    ],
)  # fmt: skip
def test_bad_store_flags_and_paths_are_one_line_errors(
    args, message, tmp_path, capsys, monkeypatch
):
    (tmp_path / "file").write_text("x")
    (tmp_path / "folder").mkdir()
    (tmp_path / "folder" / "mine.txt").write_text("keep me")
    for name, text in (("newer", '{"format": "dirl-edge/99"}'), ("garbled", "{not json")):
        (tmp_path / name).mkdir()
        (tmp_path / name / store_mod.MARKER).write_text(text)
    monkeypatch.setenv("DIRL_STORE", str(tmp_path / "default"))
    code, _out, err = cli(capsys, *[a.format(tmp=tmp_path) for a in args])
    assert code == 1 and message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()  # refused before any training
    assert (tmp_path / "newer" / store_mod.MARKER).read_text() == '{"format": "dirl-edge/99"}'
    assert "Traceback" not in err and (tmp_path / "folder" / "mine.txt").exists()
    if args[0] == "store":
        assert code == 1


def test_the_default_store_is_in_the_users_cache(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DIRL_STORE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert store_mod.default_dir() == tmp_path / "cache" / "dirl" / "edges"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert store_mod.default_dir() == tmp_path / "home" / ".cache" / "dirl" / "edges"
    monkeypatch.setenv("DIRL_STORE", "off")
    assert store_mod.default_dir() is None
    monkeypatch.setenv("DIRL_STORE", str(tmp_path / "mine"))
    code, _out, err = cli(
        capsys, "train", SPECS / "rooms9" / "phi1.yaml", "--episodes-per-edge", BUDGET,
        "--out", tmp_path / "run", "--quiet",
    )  # fmt: skip
    assert code == 0, err
    assert len(list(EdgeStore(tmp_path / "mine").records())) == len(
        read_manifest(tmp_path / "run").edges
    )


# ------------------------------------------------------------------ other methods


@pytest.mark.parametrize("method", [m for m in METHODS if not METHODS[m].edge_store])
def test_a_store_never_changes_another_methods_run(method, tmp_path, capsys):
    from tests.methods.test_conformance import task_text

    task_file = tmp_path / "task.yaml"
    task_file.write_text(task_text("rooms", method))
    store = EdgeStore(tmp_path / "store")
    with_store = train(load_task(task_file), tmp_path / "with", store=store)
    without = train(load_task(task_file), tmp_path / "without")
    assert not (tmp_path / "store").exists()  # never written, never created
    assert (
        with_store.trained_env_steps is None
        and with_store.total_env_steps == without.total_env_steps
    )

    def files(run: Path) -> dict[str, str]:
        return {
            str(p.relative_to(run)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(run.rglob("*"))
            if p.is_file() and p.name not in ("manifest.json", "curve.jsonl", "lock")
        }

    assert files(tmp_path / "with") == files(tmp_path / "without")
    code, _out, err = cli(
        capsys, "train", task_file, "--out", tmp_path / "cli", "--store", tmp_path / "store", "-q"
    )
    assert code == 0 and err.count("--store is not used") == 1
    assert not (tmp_path / "store").exists()


# ------------------------------------------------------------------ the run record's new keys


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda m: m.update(trained_env_steps=m["total_env_steps"] + 1), "trained_env_steps"),
        (lambda m: m.update(trained_env_steps=-1), "trained_env_steps"),
        (lambda m: m.update(trained_env_steps="all"), "trained_env_steps"),
        (lambda m: next(iter(m["edges"].values())).update(store_key="abc"), "store_key"),
        (lambda m: next(iter(m["edges"].values())).update(reused_env_steps=10**9), "reused_env_steps"),
        (lambda m: next(iter(m["edges"].values())).update(reused_env_steps=True), "reused_env_steps"),
    ],
)  # fmt: skip
def test_the_manifests_store_keys_are_checked(change, message, trained_store, tmp_path):
    from dirl_cli.core.errors import CheckpointError
    from dirl_cli.run.record import RunManifest

    m = json.loads((trained_store / "cold" / "manifest.json").read_text())
    assert m["trained_env_steps"] == m["total_env_steps"]
    assert all(
        len(e["store_key"]) == 64 and "reused_env_steps" not in e for e in m["edges"].values()
    )
    change(m)
    with pytest.raises(CheckpointError, match=message):
        RunManifest.from_json(m, "manifest.json")


@pytest.mark.parametrize("steps", ["steps_per_edge: 21, ", ""])
def test_a_retried_edge_is_a_record_per_attempt_and_reused_whole(tmp_path, steps):
    """An edge that gave up is retried (train.edge_retries): each attempt is a record of its
    own (the first attempt's streams; the budget left, then one of its own; with route
    horizons, ``steps`` empty, each a budget and a noise of its own), and a warm run reuses
    them all."""
    from dirl_cli.core.errors import TrainingError
    from tests.methods.test_edge_rules import QUICK_GIVEUP, _task

    task = _task(tmp_path, "reach(2, 0)", train_extra=steps + QUICK_GIVEUP)
    store = EdgeStore(tmp_path / "store")
    for run in ("cold", "warm"):
        with contextlib.suppress(TrainingError):  # the edge may well fail: retries are checked
            train(task, tmp_path / run, store=store)
    cold, warm = (read_manifest(tmp_path / r).edges["0-1"] for r in ("cold", "warm"))
    if steps:
        assert [r["attempt"] for r in cold.retries] == [0, 1, 2]  # edge_retries: 3
    assert cold.retries  # the first try gave up
    assert len(list(store.records())) == len(cold.retries) + 1  # one record per attempt
    assert run_files(tmp_path / "cold") == run_files(tmp_path / "warm")
    assert warm.store_key == cold.store_key and warm.retries == cold.retries
    assert warm.reused_env_steps == warm.env_steps == cold.env_steps  # every attempt reused


def test_compare_and_sweep_tables_mark_runs_that_reused_store_edges(tmp_path):
    """curves.csv and results.csv carry trained_env_steps and reused_edges (empty for a
    method without a store); env_steps stays the total; the readers take old tables too."""
    import csv

    from dirl_cli.sweep.compare import CURVE_FIELDS, read_curves
    from tests.conftest import dirl, write_task
    from tests.test_compare import TINY

    task = write_task(
        tmp_path / "tmp" / "tiny.yaml", TINY, evaluate={"episodes": 20, "horizon": 60}
    )
    rows = {}
    for out in ("cold", "warm"):
        res = dirl("compare", task, "--methods", "dirl", "--seeds", "0", "--out",
                   tmp_path / out, "--store", tmp_path / "S", "--backend", "serial",
                   "--eval-episodes", "10", "-q")  # fmt: skip
        assert res.returncode == 0, res.stderr
        rows[out] = read_curves(tmp_path / out / "curves.csv")
        with open(tmp_path / out / "results.csv", newline="") as f:
            rows[out + "-results"] = list(csv.DictReader(f))
    for table in ("", "-results"):
        cold = {r["method"]: r for r in rows["cold" + table] if r.get("kind", "final") == "final"}
        warm = {r["method"]: r for r in rows["warm" + table] if r.get("kind", "final") == "final"}
        assert cold["dirl"]["reused_edges"] == "0"
        assert cold["dirl"]["trained_env_steps"] == cold["dirl"]["env_steps"]
        assert int(warm["dirl"]["reused_edges"]) > 0 and warm["dirl"]["trained_env_steps"] == "0"
        assert warm["dirl"]["env_steps"] == cold["dirl"]["env_steps"]
    # a method without a store (its job has none): both columns empty
    from dirl_cli.sweep.compare import curve_rows
    from dirl_cli.sweep.jobs import store_counts

    m = read_manifest(Path(rows["warm"][0]["run_dir"]))
    assert store_counts(m, None) == {"trained_env_steps": "", "reused_edges": ""}
    plain = {**rows["warm-results"][0], "trained_env_steps": "", "reused_edges": ""}
    assert all(r["reused_edges"] == r["trained_env_steps"] == "" for r in curve_rows([plain]))
    # readers: summarize_compare on the wider table; an old table without the columns
    res = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "summarize_compare.py"),
                          str(tmp_path / "warm" / "curves.csv")],
                         capture_output=True, text=True, cwd=ROOT, timeout=120)  # fmt: skip
    assert res.returncode == 0 and "dirl" in res.stdout, res.stderr
    old = tmp_path / "old.csv"
    with open(old, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CURVE_FIELDS, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows["warm"])
    assert len(read_curves(old)) == len(rows["warm"])
    res = dirl("compare", task, "--methods", "dirl", "--seeds", "0", "--out",
               tmp_path / "warm", "--store", tmp_path / "S", "--backend", "serial",
               "--eval-episodes", "10", "-q")  # a resume: every job done, rows kept  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert read_curves(tmp_path / "warm" / "curves.csv") == rows["warm"]
