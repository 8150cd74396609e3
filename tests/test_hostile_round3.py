"""Hostile input, round three (issue 33): files that are not what they seem (FIFOs, links),
sizes before content, text to the terminal, and the small lies (`dirl store gc` on a
read-only store, temporary files an env leaves behind)."""

from __future__ import annotations

import json
import os
import stat
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from dirl_cli import checkpoint as ck
from dirl_cli import jsonio, safeio
from dirl_cli.errors import CheckpointError, one_line, sanitize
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
        code, out, err = cli(capsys, "store", "gc", "--store", root)
    finally:
        for p, m in modes.items():
            p.chmod(m)
    assert code == 0 and "Traceback" not in err, err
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
    monkeypatch.setattr(store_mod.shutil, "rmtree", lambda *a, **k: None)
    code, out, err = cli(capsys, "store", "gc", "--store", root)
    assert code == 0 and "0 damaged records" in out and "could not remove 1" in out, out
    assert d.is_dir()


def test_building_pointmaze_leaves_no_temporary_file(tmp_path, monkeypatch):
    pytest.importorskip("gymnasium_robotics")
    from dirl_cli.bind import bind_task
    from dirl_cli.config import load_task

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
    from dirl_cli import extras

    monkeypatch.setattr(extras, "_PROBLEM", {})
    assert extras.missing("json") == [] and extras.problem("json") == ""
    assert extras.missing("surely_not_a_module_dirl") == ["surely_not_a_module_dirl"]
    assert extras.problem("surely_not_a_module_dirl") == "not installed"
    assert set(extras._PROBLEM) == {"json", "surely_not_a_module_dirl"}
    assert sys.modules.get("json") is not None

