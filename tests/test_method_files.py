"""The content of every method's run files is checked on load (issue 19): NaN, Inf, float16
and int64 tensors in final policies and resume states, damaged start-state pools and a
`method` in manifest.json that task.yaml does not say are one-line errors (exit 1), never
"success 0.000", a traceback or DiRL trained inside a QRM run. The manifest's checksums are
updated after each damage, so only the content checks can catch it."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")

from dirl_cli.lifecycle.train import override, train
from tests.conftest import StopAfter
from tests.methods import test_ravi
from tests.methods.test_conformance import task_text
from tests.test_run_integrity import cli

ROOT = Path(__file__).resolve().parents[1]


def _task(base: Path, method: str, seed: int = 1):
    """The tiny 9-rooms phi2 task of the conformance tests, trained by ``method``."""
    from dirl_cli.task.config import load_task

    p = base / f"{method}.yaml"
    p.write_text(task_text("rooms", method))
    return override(load_task(p), seed=seed)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A complete tiny run of each method but DiRL, and interrupted ones to resume."""
    base = tmp_path_factory.mktemp("methods")
    out = {}
    for m in ("qrm", "crm", "hrm", "spectrl", "tltl", "ravi"):
        out[m] = base / m
        train(_task(base, m), out[m])
    with pytest.raises(KeyboardInterrupt):
        train(_task(base, "crm", seed=2), base / "crm-cut", callback=StopAfter(2))
    out["crm-cut"] = base / "crm-cut"
    with pytest.raises(KeyboardInterrupt):
        train(
            _task(base, "ravi", seed=4),
            base / "ravi-cut",
            callback=test_ravi._StopAfterFirstRound(),
        )
    out["ravi-cut"] = base / "ravi-cut"
    return out


def _rehash(d: Path, rel: str) -> None:
    """Record the damaged file's checksum wherever the manifest names it."""
    sha = hashlib.sha256((d / rel).read_bytes()).hexdigest()
    m = json.loads((d / "manifest.json").read_text())

    def walk(x):
        if isinstance(x, dict):
            if rel in (x.get("file"), x.get("weights")):
                x["sha256" if "sha256" in x else "weights_sha256"] = sha
            if x.get("states") == rel:
                x["states_sha256"] = sha
            for v in x.values():
                walk(v)
        elif isinstance(x, list):
            for v in x:
                walk(v)

    walk(m)
    if rel.startswith("checkpoint/") and "checkpoint" in m.get("method_data", {}):
        # QRM/CRM/HRM record their one checkpoint file by hash until the run is complete
        m["method_data"]["checkpoint"]["sha256"] = sha
    (d / "manifest.json").write_text(json.dumps(m, indent=2))


def _damage_tensor(path: Path, how: str) -> None:
    from safetensors.numpy import load, save

    t = load(path.read_bytes())
    key = next(k for k, v in t.items() if v.dtype.kind == "f" and v.size)
    a = t[key].copy()
    if how == "nan":
        a.flat[0] = np.nan
    elif how == "inf":
        a.flat[0] = np.inf
    elif how == "float16":
        a = a.astype(np.float16)
    elif how == "int64":
        a = a.astype(np.int64)
    t[key] = a
    path.write_bytes(save(t))


FINAL = {"qrm": "policy/final.safetensors", "crm": "policy/final.safetensors",
         "hrm": "policy/final.safetensors", "spectrl": "policy/final.safetensors",
         "tltl": "policy/final.safetensors"}  # fmt: skip
WORDS = {"nan": "holds NaN or infinite values", "inf": "holds NaN or infinite values",
         "float16": "is float16, expected float32 or float64",
         "int64": "is int64, expected float32 or float64"}  # fmt: skip


@pytest.mark.parametrize("how", list(WORDS))
@pytest.mark.parametrize("method", list(FINAL))
def test_a_damaged_final_policy_is_refused(runs, tmp_path, capsys, method, how):
    d = tmp_path / "run"
    shutil.copytree(runs[method], d)
    _damage_tensor(d / FINAL[method], how)
    _rehash(d, FINAL[method])
    code, out, err = cli(capsys, "eval", d, "--episodes", "5")
    assert code == 1 and "success" not in out, (out, err)
    assert WORDS[how] in err and err.count("\n") == 1, err


@pytest.mark.parametrize("how", list(WORDS))
def test_a_damaged_resume_state_is_refused(runs, tmp_path, capsys, how):
    d = tmp_path / "run"
    shutil.copytree(runs["crm-cut"], d)
    rel = "checkpoint/learner.safetensors"
    assert (d / rel).is_file(), sorted(p.name for p in d.rglob("*"))
    _damage_tensor(d / rel, how)
    _rehash(d, rel)
    before = (d / "manifest.json").read_text()
    code, _, err = cli(capsys, "train", "--resume", d, "--quiet")
    assert code == 1 and WORDS[how] in err, err
    after = json.loads((d / "manifest.json").read_text())
    assert after == json.loads(before) | {"status": after["status"]}, "trained on"
    assert after["status"] != "complete"


POOLS = {
    "nan": (lambda p: np.where(np.arange(p.size).reshape(p.shape) == 0, np.nan, p), "NaN or infinite"),
    "7 columns": (lambda p: np.zeros((len(p), 7)), "must have shape (n, 2)"),
    "in a wall": (lambda p: np.full_like(p, -5.0), "lies outside the world"),
    "int64": (lambda p: p.astype(np.int64), "must be a float array"),
}  # fmt: skip


@pytest.mark.parametrize("kind", list(POOLS))
def test_a_damaged_start_state_pool_is_refused(runs, tmp_path, capsys, kind):
    d = tmp_path / "run"
    shutil.copytree(runs["ravi-cut"], d)
    pool = next(p for p in sorted((d / "ravi").glob("pool-*.npy")) if len(np.load(p)))
    change, words = POOLS[kind]
    np.save(pool, change(np.load(pool)))
    _rehash(d, str(pool.relative_to(d)))
    code, _, err = cli(capsys, "train", "--resume", d, "--quiet")
    assert code == 1 and words in err, err


@pytest.mark.parametrize("method", ["qrm", "ravi"])
def test_a_manifest_method_that_task_yaml_does_not_say_is_refused(runs, tmp_path, capsys, method):
    d = tmp_path / "run"
    shutil.copytree(runs[method], d)
    m = json.loads((d / "manifest.json").read_text())
    m["method"] = "dirl"
    (d / "manifest.json").write_text(json.dumps(m))
    for args in (["eval", d, "--episodes", "5"], ["train", "--resume", d, "--quiet"]):
        code, _, err = cli(capsys, *args)
        assert code == 1 and "the run's method is 'dirl'" in err, err
