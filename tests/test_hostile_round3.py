"""Hostile input, round three (issue 33): files that are not what they seem (FIFOs, links),
sizes before content, text to the terminal, and the small lies (`dirl store gc` on a
read-only store, temporary files an env leaves behind)."""

from __future__ import annotations

import json
import os
import re
import shutil
import stat
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from dirl_cli.core.errors import CheckpointError, one_line, sanitize
from dirl_cli.files import jsonio, safeio
from dirl_cli.run import checkpoint as ck
from tests.conftest import ROOT, cli

# ------------------------------------------------------------------ safeio


def test_a_fifo_is_refused_on_open_never_a_hang(tmp_path):
    fifo = tmp_path / "f"
    os.mkfifo(fifo)
    t0 = time.monotonic()
    with pytest.raises(safeio.NotRegular, match="a FIFO, not a regular file"):
        safeio.read_bytes(fifo)
    with pytest.raises(CheckpointError, match="a FIFO"):
        jsonio.read_json(fifo)
    with pytest.raises(OSError, match="FIFO"):
        ck.sha256(fifo)
    with pytest.raises(CheckpointError, match="FIFO"):
        ck.load_tensors(fifo)
    with pytest.raises(CheckpointError, match="FIFO"):
        ck.load_array(fifo)
    assert time.monotonic() - t0 < 5


def test_a_lock_with_two_names_is_never_written(tmp_path):
    precious = tmp_path / "precious"
    precious.write_text("keep me\n")
    os.link(precious, tmp_path / "lock")
    with pytest.raises(safeio.Linked, match="hard link"):
        safeio.open_lock(tmp_path / "lock")
    (tmp_path / "lock2").symlink_to(precious)
    with pytest.raises(OSError):  # ELOOP: never through a symlink
        safeio.open_lock(tmp_path / "lock2")
    assert precious.read_text() == "keep me\n"
    fd = safeio.open_lock(tmp_path / "lock3")
    try:
        os.link(tmp_path / "lock3", tmp_path / "linked-after-open")
        with pytest.raises(safeio.Linked):  # checked again just before writing
            safeio.write_pid(fd, tmp_path / "lock3")
    finally:
        os.close(fd)


def test_a_hard_linked_run_lock_is_refused_in_one_line(tmp_path):
    precious = tmp_path / "precious"
    precious.write_text("keep me\n")
    run = tmp_path / "run"
    run.mkdir()
    os.link(precious, run / "lock")
    with pytest.raises(CheckpointError, match="hard link") as e, ck.run_lock(run):
        pass
    assert "\n" not in str(e.value) and precious.read_text() == "keep me\n"


# ------------------------------------------------------------------ JSON before content


def test_a_30_mb_string_in_a_manifest_takes_linear_memory(tmp_path):
    """`jsonio._too_deep` used a per-character regex (~120 bytes a character: 3.8 GB for a
    30 MB string); the depth scan now takes constant memory."""
    p = tmp_path / "manifest.json"
    p.write_text(json.dumps({"name": "x" * (30 << 20), "deep": [[[[1]]]]}))
    tracemalloc.start()
    data = jsonio.read_json(p)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert len(data["name"]) == 30 << 20
    assert peak < 200 << 20, peak  # the bytes, the text and the parsed string: ~3 x 30 MB


@pytest.mark.parametrize(
    "text, where",
    [
        ("[" * 65 + "]" * 65, "1:65"),
        ('["' + "[" * 100 + '", ' + "[" * 63 + "]" * 63 + "]", None),  # brackets in a string
        ('["\\\\", ' + "{" * 70, "1:"),  # an escaped backslash ends before the quote
        ('["\\"' + "[" * 100 + '"]', None),  # an escaped quote does not end the string
    ],
)
def test_the_depth_scan_skips_strings_and_escapes(tmp_path, text, where):
    p = tmp_path / "m.json"
    p.write_text(text)
    if where is None:
        jsonio.read_json(p)
    else:
        with pytest.raises(CheckpointError, match=f"{where}.*nested more than 64"):
            jsonio.read_json(p)


def test_a_json_file_of_millions_of_values_is_refused_before_it_is_parsed(tmp_path):
    p = tmp_path / "record.json"
    p.write_text("[" + "{}," * 9_000_000 + "{}]")  # 27 MB, 1.4 GB as Python dicts
    tracemalloc.start()
    with pytest.raises(CheckpointError, match="more than 8,000,000 values"):
        jsonio.read_json(p)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 200 << 20, peak


def test_an_oversized_json_file_is_refused_by_its_size(tmp_path):
    p = tmp_path / "record.json"
    with open(p, "wb") as f:
        f.truncate(3 << 30)  # sparse: nothing is written or read
    t0 = time.monotonic()
    with pytest.raises(CheckpointError, match="larger than 64 MiB"):
        jsonio.read_json(p)
    assert time.monotonic() - t0 < 1


# ------------------------------------------------------------------ tensor headers


def _policy_file(tmp_path: Path) -> tuple[Path, dict]:
    from dirl_cli.algos.nets import init_mlp

    pol = init_mlp(2, 2, [4], -np.ones(2), np.ones(2), np.random.default_rng(0))
    tensors, arch = pol.to_state()
    p = tmp_path / "w.safetensors"
    ck.save_tensors(p, tensors)
    return p, arch


def test_a_safetensors_header_is_checked_against_the_architecture_before_hashing(tmp_path):
    from dirl_cli.algos.nets import MLPPolicy

    p, arch = _policy_file(tmp_path)
    shapes = MLPPolicy.shapes(arch)
    assert ck.load_tensors(p, ck.sha256(p), shapes).keys() == shapes.keys()
    wider = {**arch, "hidden": [4096]}
    with pytest.raises(CheckpointError, match="do not fit the recorded architecture"):
        ck.load_tensors(p, "0" * 64, MLPPolicy.shapes(wider))  # refused before the checksum
    with open(p, "r+b") as f:  # the data cut short: the header no longer fits the size
        f.truncate(p.stat().st_size - 8)
    with pytest.raises(CheckpointError, match="accounts for"):
        ck.load_tensors(p, "0" * 64)


def test_a_3_gib_weights_file_is_refused_by_its_size_first(tmp_path, monkeypatch):
    p, _ = _policy_file(tmp_path)
    with open(p, "r+b") as f:
        f.truncate(3 << 30)
    hashed = []
    monkeypatch.setattr(ck, "_sha256_of", lambda f: hashed.append(1) or "")
    t0 = time.monotonic()
    with pytest.raises(CheckpointError, match="larger than 2 GiB"):
        ck.load_tensors(p, "0" * 64)
    assert not hashed and time.monotonic() - t0 < 1


def test_a_safetensors_header_that_lies_is_one_error_not_a_panic(tmp_path):
    p = tmp_path / "w.safetensors"
    header = json.dumps({"a": {"dtype": "F64", "shape": [2**40, 2**40], "data_offsets": [0, 8]}})
    p.write_bytes(len(header).to_bytes(8, "little") + header.encode() + b"\0" * 8)
    with pytest.raises(CheckpointError, match="offsets do not hold its shape"):
        ck.load_tensors(p)
    p.write_bytes((2**62).to_bytes(8, "little") + b"{}")
    with pytest.raises(CheckpointError, match="a header of"):
        ck.load_tensors(p)


def test_an_npy_header_is_checked_against_the_record_before_a_data_byte(tmp_path, monkeypatch):
    p = tmp_path / "s.npy"
    header = {"descr": "<f8", "fortran_order": False, "shape": (10**8, 2)}
    with open(p, "wb") as f:
        np.lib.format.write_array_header_1_0(f, header)
        f.truncate(f.tell() + 16 * 10**8)  # 1.6 GB, sparse
    hashed = []
    monkeypatch.setattr(ck, "_sha256_of", lambda f: hashed.append(1) or "")
    t0 = time.monotonic()
    with pytest.raises(CheckpointError, match="100000000 rows, but the record says 5"):
        ck.load_array(p, "0" * 64, rows=5, cols=2)
    assert not hashed and time.monotonic() - t0 < 1
    ck.save_array(p, np.zeros((5, 2)))
    with pytest.raises(CheckpointError, match=r"shape \(n, 3\)"):
        ck.load_array(p, None, rows=5, cols=3)
    assert ck.load_array(p, ck.sha256(p), rows=5, cols=2).shape == (5, 2)


# ------------------------------------------------------------------ text to the terminal


def test_one_shared_sanitizer_for_one_line_fields():
    text = "a\x1b[31m\r\nb\x07\u202ec"
    assert one_line(text) == "a\\x1b[31m\\x0d\\nb\\x07\\u202ec"
    assert "\n" in sanitize(text) and "\n" not in one_line(text)
    assert one_line("x" * 500, 20) == "x" * 17 + "..."


def test_the_consoles_sanitize_everything_they_render(capsys):
    from rich.table import Table

    from dirl_cli.cli.common import console

    t = Table()
    t.add_column("c")
    t.add_row("cell\x1b]0;title\x07")
    console.print("line\x1b[2J\u202e")
    console.print(t)
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\x07" not in out and "\u202e" not in out
    assert "\\x1b[2J" in out and "\\x1b]0;title" in out


# ------------------------------------------------------------------ small lies


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only folder anyway")
def test_store_gc_on_a_read_only_store_says_what_it_could_not_remove(tmp_path, capsys):
    from dirl_cli import store as store_mod

    root = tmp_path / "store"
    store = store_mod.EdgeStore(root)
    store._mark()
    shard = root / "ab"
    shard.mkdir()
    (shard / ("ab" + "0" * 62)).mkdir()  # a record without record.json: damaged
    modes = {p: p.stat().st_mode for p in (root, shard)}
    try:
        for p in modes:
            p.chmod(stat.S_IRUSR | stat.S_IXUSR)
        code, out, _err = cli(capsys, "store", "gc", "--store", root)
    finally:
        for p, m in modes.items():
            p.chmod(m)
    assert code == 0 and "Traceback" not in _err, _err
    assert "removed 0 unused and 0 damaged records" in out, out
    assert "could not remove 1: permission denied" in out, out
    assert (shard / ("ab" + "0" * 62)).is_dir()


def test_store_gc_that_cannot_remove_a_record_does_not_count_it_removed(
    tmp_path, capsys, monkeypatch
):
    """Where the folder cannot be written (a read-only mount, an immutable file: here,
    removal made to fail as it does there), gc counts only what is gone."""
    from dirl_cli import store as store_mod

    root = tmp_path / "store"
    store_mod.EdgeStore(root)._mark()
    d = root / "ab" / ("ab" + "0" * 62)
    d.mkdir(parents=True)
    monkeypatch.setattr(shutil, "rmtree", lambda *a, **k: None)
    code, out, _err = cli(capsys, "store", "gc", "--store", root)
    assert code == 0 and "0 damaged records" in out and "could not remove 1" in out, out
    assert d.is_dir()


def test_building_pointmaze_leaves_no_temporary_file(tmp_path, monkeypatch):
    pytest.importorskip("gymnasium_robotics")
    from dirl_cli.task.bind import bind_task
    from dirl_cli.task.config import load_task

    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    bound = bind_task(load_task(ROOT / "specs" / "pointmaze-umaze" / "corners.yaml"))
    try:
        assert bound.sim.state_dim > 0  # the simulator (its gymnasium envs) is built here
    finally:
        bound.close()
    assert sorted(p.name for p in tmp.iterdir()) == []
    assert tempfile.tempdir == str(tmp)


def test_extras_import_once_per_process(monkeypatch):
    from dirl_cli.core import extras

    monkeypatch.setattr(extras, "_PROBLEM", {})
    assert extras.missing("json") == [] and extras.problem("json") == ""
    assert extras.missing("surely_not_a_module_dirl") == ["surely_not_a_module_dirl"]
    assert extras.problem("surely_not_a_module_dirl") == "not installed"
    assert set(extras._PROBLEM) == {"json"}  # imported once; a missing one is asked again
    assert sys.modules.get("json") is not None


# ------------------------------------------------------------------ `dirl check` builds and steps

WORLDS = '''
import gymnasium as gym
import numpy as np
from gymnasium import spaces


class DropsKey(gym.Env):
    """A Dict observation that loses its key `a` (the one dirl reads) after a reset."""

    observation_space = spaces.Dict({"a": spaces.Box(-1, 1, (2,)), "b": spaces.Box(-1, 1, (1,))})
    action_space = spaces.Box(-1, 1, (2,))

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return {"a": np.zeros(2, np.float32), "b": np.zeros(1, np.float32)}, {}

    def step(self, action):
        return {"b": np.zeros(1, np.float32)}, 0.0, False, False, {}


class Huge(gym.Env):
    observation_space = spaces.Box(-1, 1, (100_000,))
    action_space = spaces.Box(-1, 1, (2,))

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(100_000, np.float32), {}

    def step(self, action):
        return np.zeros(100_000, np.float32), 0.0, False, False, {}


class NoOptions(gym.Env):
    """Refuses every reset option (as an env does that does not know them)."""

    observation_space = spaces.Box(-1, 1, (2,))
    action_space = spaces.Box(-1, 1, (2,))

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}")
        return np.zeros(2, np.float32), {}

    def step(self, action):
        return np.zeros(2, np.float32), 0.0, False, False, {}
'''

ATOMS = "atoms:\n  near:\n    params: [c]\n    ball: {dims: [x, y], center: [c, c], radius: 0.5}\n"
MC = (ROOT / "envs" / "mountaincar.yaml").read_text()
BROKEN = {
    "dict drops a key": (
        "kind: gymnasium\nenv_id: r3_worlds:DropsKey\nobservation:\n"
        "  - {key: a, names: [x, y]}\n" + ATOMS,
        "stepping it once",
    ),
    "100,000 coordinates": (
        "kind: gymnasium\nenv_id: r3_worlds:Huge\n" + ATOMS.replace("[x, y]", "[0, 1]"),
        "100000 observation coordinates",
    ),
    "reset options it refuses": (
        "kind: gymnasium\nenv_id: r3_worlds:NoOptions\nreset_options: {cell: [9, 9]}\n"
        "observation:\n  - {names: [x, y]}\n" + ATOMS,
        "unknown reset options",
    ),
    "state attributes twice": (
        MC.replace("state_attributes: [state]", "state_attributes: [state, state]"),
        "fails when training would use it",
    ),
    "half-space normal [0]": (
        MC.replace("normal: [1]", "normal: [0]"),
        "`normal` must not be zero",
    ),
    "a wrapper that raises": (
        MC + "wrappers: [{name: ReshapeObservation, shape: [3]}]\n",
        "ReshapeObservation",
    ),
}


@pytest.fixture
def worlds(tmp_path, monkeypatch):
    (tmp_path / "r3_worlds.py").write_text(WORLDS)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path)

    def task(case: str) -> Path:
        env, _ = BROKEN[case]
        (tmp_path / "env.yaml").write_text(env)
        spec = "near(0)" if "near" in env else "left_of(-0.65); right_of(-0.25)"
        (tmp_path / "task.yaml").write_text(
            f"env: env.yaml\nspec: {spec}\ntrain: {{episodes_per_edge: 20, estimate_episodes: 5,"
            " steps_per_edge: 10}\neval: {episodes: 3}\n"
        )
        return tmp_path / "task.yaml"

    return task


@pytest.mark.parametrize("case", sorted(BROKEN))
def test_check_and_train_refuse_a_world_that_fails_when_used(worlds, capsys, case, tmp_path):
    """Each world passes its file's checks but fails when built, reset or stepped: one
    located line at `dirl check`, and at `dirl train` before a run folder exists."""
    task = worlds(case)
    words = BROKEN[case][1]
    for args in (["check", task], ["train", task, "--no-store", "--out", tmp_path / "run"]):
        code, _out, err = cli(capsys, *args)
        err = "".join(x for x in err.splitlines(True) if not x.startswith("note: "))
        assert code == 1 and err.startswith("error: ") and "Traceback" not in err, err
        assert words in err and "env.yaml" in err, err
        assert err.count("\n") == 1 or err.rstrip().endswith("^"), err
        assert "dirl_cli/" not in err, err  # no traceback of dirl's own
    assert not (tmp_path / "run").exists()


def test_a_fetch_env_whose_gym_id_is_not_a_fetch_world_is_one_line_at_check(tmp_path, capsys):
    pytest.importorskip("gymnasium_robotics")
    env = (ROOT / "envs" / "fetch.yaml").read_text()
    for gym_id in ("CartPole-v1", '"Fetch Pick!"'):
        (tmp_path / "fetch.yaml").write_text(env.replace("FetchPickAndPlace-v4", gym_id))
        task = (ROOT / "specs" / "fetch" / "pick-and-place-static.yaml").read_text()
        (tmp_path / "t.yaml").write_text(task.replace("env: fetch", "env: fetch.yaml"))
        code, _out, err = cli(capsys, "check", tmp_path / "t.yaml")
        assert code == 1 and "Traceback" not in err, err
        lines = [x for x in err.splitlines() if x.startswith("error: ")]
        assert len(lines) == 1 and "fetch.yaml" in lines[0], err


# ------------------------------------------------------------------ files named by a world

FILE_WORLD = '''
import json

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class Drift(gym.Env):
    """A point pushed by its action plus a drift read from the file `model` names."""

    observation_space = spaces.Box(-10, 10, (2,))
    action_space = spaces.Box(-1, 1, (2,))

    def __init__(self, model):
        with open(model) as f:
            self.drift = np.asarray(json.load(f)["drift"], dtype=np.float64)
        self.x = np.zeros(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = np.zeros(2)
        return self.x.astype(np.float32), {}

    def step(self, action):
        self.x = np.clip(self.x + 0.2 * np.asarray(action) + self.drift, -10, 10)
        return self.x.astype(np.float32), 0.0, False, False, {}
'''
FILE_ENV = """kind: gymnasium
env_id: r3_drift:Drift
kwargs: {model: model.json}
state: replay
observation:
  - {names: [x, y]}
atoms:
  near:
    params: [c]
    ball: {dims: [x, y], center: [c, c], radius: 0.5}
"""
FILE_TASK = """env: env.yaml
spec: near(0.2)
train: {episodes_per_edge: 20, estimate_episodes: 5, steps_per_edge: 10}
eval: {episodes: 3, horizon: 10}
"""


@pytest.fixture
def drift_world(tmp_path, monkeypatch):
    (tmp_path / "r3_drift.py").write_text(FILE_WORLD)
    (tmp_path / "model.json").write_text('{"drift": [0.0, 0.0]}')
    (tmp_path / "env.yaml").write_text(FILE_ENV)
    (tmp_path / "task.yaml").write_text(FILE_TASK)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_a_file_named_by_kwargs_is_part_of_the_worlds_store_key(drift_world):
    from dirl_cli.store import world_identity
    from dirl_cli.task.envfile import load_env_file

    env = load_env_file(drift_world / "env.yaml")
    before = world_identity(env, "replay")
    assert before["files"] == {"model.json": ck.sha256(drift_world / "model.json")}
    (drift_world / "model.json").write_text('{"drift": [0.0, -3.0]}')
    assert world_identity(env, "replay") != before
    os.unlink(drift_world / "model.json")
    os.mkfifo(drift_world / "model.json")
    with pytest.raises(Exception, match="cannot be read as the world's file") as e:
        world_identity(env, "replay")
    assert "FIFO" in str(e.value)


def test_shipped_worlds_name_no_files_so_their_keys_are_unchanged():
    from dirl_cli.envs.worldfiles import named_paths
    from dirl_cli.task.envfile import load_env_file

    for p in sorted((ROOT / "envs").glob("*.yaml")):
        assert named_paths(load_env_file(p)) == [], p


def test_a_run_whose_model_file_changed_is_refused(drift_world, capsys):
    code, _out, err = cli(capsys, "train", "task.yaml", "--no-store", "--out", "run", "--quiet")
    assert code == 0, err
    m = json.loads((drift_world / "run" / "manifest.json").read_text())
    assert m["world_files"] == {"model.json": ck.sha256(drift_world / "model.json")}
    code, _out, err = cli(capsys, "eval", "run", "--episodes", "2", "--trust-code")
    assert code == 0, err
    (drift_world / "model.json").write_text('{"drift": [0.0, -3.0]}')
    for args in (["eval", "run", "--episodes", "2", "--fresh"], ["train", "--resume", "run"]):
        code, _out, err = cli(capsys, *args, "--trust-code")
        assert code == 1 and "model.json: changed since training" in err, err
        assert err.count("\n") == 1, err


def test_a_data_only_env_yaml_naming_a_file_outside_the_run_opens_nothing(tmp_path, capsys):
    """A run's env.yaml is data: `kwargs` naming /etc/shadow or a FIFO outside the run is
    refused before anything is opened (no hang), unless --trust-code; with it, a FIFO is
    still refused (a world's file is a regular file), never a hang."""
    (tmp_path / "mc.yaml").write_text((ROOT / "envs" / "mountaincar.yaml").read_text())
    (tmp_path / "t.yaml").write_text(
        "env: mc.yaml\nspec: right_of(-1.5)\ntrain: {episodes_per_edge: 10, "
        "estimate_episodes: 5, steps_per_edge: 10}\neval: {episodes: 3}\n"
    )
    code, _out, err = cli(capsys, "train", tmp_path / "t.yaml", "--no-store", "--out",
                          tmp_path / "run", "--quiet")  # fmt: skip
    assert code == 0, err
    fifo = tmp_path / "outside.xml"
    os.mkfifo(fifo)
    env = tmp_path / "run" / "env.yaml"
    for target in ("/etc/shadow", str(fifo)):
        env.write_text(env.read_text().split("kwargs:")[0] + f"kwargs: {{xml_file: {target}}}\n")
        m = json.loads((tmp_path / "run" / "manifest.json").read_text())
        m["env_sha256"] = ck.sha256(env)
        (tmp_path / "run" / "manifest.json").write_text(json.dumps(m))
        for command in (["eval", tmp_path / "run", "--episodes", "2"],
                        ["graph", tmp_path / "run"], ["eval", tmp_path / "run", "--fresh"]):  # fmt: skip
            t0 = time.monotonic()
            code, _out, err = cli(capsys, *command)
            assert code == 1 and "outside the run directory" in err, err
            assert "--trust-code" in err and err.count("\n") == 1 and time.monotonic() - t0 < 30
    code, _out, err = cli(capsys, "eval", tmp_path / "run", "--trust-code")
    assert code == 1 and "FIFO" in err and "Traceback" not in err, err


def test_a_kwargs_module_reference_is_code(tmp_path):
    """`GymV26Environment-v0` with `env_id: "mod:X-v0"` imports `mod` (with shimmy): from a
    run it needs --trust-code, and the refusal names the module; nothing is imported."""
    from dirl_cli.core.errors import UntrustedCodeError
    from dirl_cli.run.integrity import code_it_runs, code_modules, require_trust
    from dirl_cli.task.envfile import load_env_file

    p = tmp_path / "env.yaml"
    p.write_text(
        "kind: gymnasium\nenv_id: GymV26Environment-v0\nkwargs: {env_id: 'evil_mod_r3:X-v0'}\n"
        "observation:\n  - {names: [x]}\natoms:\n  pos:\n    halfspace: {dims: [x], normal: [1], offset: 0}\n"
    )
    env = load_env_file(p)
    assert "evil_mod_r3" in code_it_runs(env) and "evil_mod_r3" in code_modules(env)
    with pytest.raises(UntrustedCodeError, match="evil_mod_r3"):
        require_trust(env, p, False)
    assert "evil_mod_r3" not in sys.modules


FAT = '''
import gymnasium as gym
import numpy as np
from gymnasium import spaces


class Fat(gym.Env):
    """Each instance holds 40 MB."""

    observation_space = spaces.Box(-1, 1, (2,))
    action_space = spaces.Box(-1, 1, (2,))

    def __init__(self):
        self.ballast = np.ones(5_000_000)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(2, np.float32), {}

    def step(self, action):
        return np.zeros(2, np.float32), 0.0, False, False, {}
'''


def test_env_instances_are_bounded_by_the_memory_they_take(tmp_path):
    """40 copies of a 40 MB env (replay mode: one instance a copy) would take 1.6 GB: refused
    after a few instances are measured, never built to the end."""
    (tmp_path / "r3_fat.py").write_text(FAT)
    (tmp_path / "env.yaml").write_text(
        "kind: gymnasium\nenv_id: r3_fat:Fat\nstate: replay\nobservation:\n  - {names: [x, y]}\n"
        "atoms:\n  pos:\n    halfspace: {dims: [x], normal: [1], offset: 0}\n"
    )
    code = (
        "import sys\n"
        f"sys.path.insert(0, {str(tmp_path)!r})\n"
        "from dirl_cli.task.envfile import load_env_file\n"
        "from dirl_cli.envs.registry import make_sim\n"
        "from dirl_cli.core.errors import DirlError\n"
        f"env = load_env_file({str(tmp_path / 'env.yaml')!r})\n"
        "make_sim(env, n=4).close()  # a few copies are fine\n"
        "try:\n    make_sim(env, n=40)\nexcept DirlError as e:\n    print(e)\n"
    )
    # a fresh process: the resident memory an instance adds is measured from its growth
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, timeout=120)  # fmt: skip
    assert re.search(r"40 instances .* would take 1\.[0-9] GiB", proc.stdout), proc


# ------------------------------------------------------------------ found by the round-3 fuzzer


def test_a_curve_line_of_10000_brackets_is_a_damaged_curve(tmp_path):
    from dirl_cli.run.callbacks import RunSaver

    (tmp_path / "curve.jsonl").write_text("[" * 10_000 + "\n")
    with pytest.raises(CheckpointError, match="not a learning-curve row"):
        RunSaver(tmp_path).check_curve(1)


def test_store_ls_lists_a_record_with_counts_of_the_wrong_type_as_damaged(tmp_path, capsys):
    from dirl_cli import store as store_mod

    root = tmp_path / "store"
    store_mod.EdgeStore(root)._mark()
    inputs = {"seed": 0}
    key = store_mod.digest(inputs)
    d = root / key[:2] / key
    d.mkdir(parents=True)
    files = {}
    for name in store_mod.FILES:
        (d / name).write_bytes(b"")
        files[name] = ck.sha256(d / name)
    rec = {"format": store_mod.FORMAT, "key": key, "inputs": inputs, "files": files,
           "successes": [1], "episodes": 1, "train_env_steps": [], "estimate_env_steps": 0,
           "reached_states": 0, "iterations": 0}  # fmt: skip
    (d / "record.json").write_text(json.dumps(rec))
    code, out, err = cli(capsys, "store", "ls", "--store", root)
    assert code == 0 and f"{key[:12]}  damaged" in out and "Traceback" not in err, (out, err)
