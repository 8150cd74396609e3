"""Damaged, edited and foreign run directories, through the real CLI entry point.

Every class of damage (issue 9's audit) is applied to a copy of a real tiny run, and each
run command (`dirl eval`, `dirl export`, `dirl graph RUN`, `dirl train --resume`) must end
with a one-line error naming what is wrong (exit 1): no traceback, nothing trained, written
or evaluated. Also: the trust model (`--trust-code`), symlinks out of the run, the honest
run state (flock), the exit-code conventions and `dirl eval --json` on failure.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")  # the export checks

from dirl_cli.lifecycle.train import train  # noqa: E402
from dirl_cli.task.config import load_task  # noqa: E402
from tests.conftest import RUN_COMMANDS, StopAfter, cli  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TASK = f"""name: tiny
env: {ROOT / "envs" / "rooms9.yaml"}
spec: reach(1, 0)
train:
  episodes_per_edge: 3000
  estimate_episodes: 50
eval:
  episodes: 20
  horizon: 40
seed: 3
"""
COMMANDS = RUN_COMMANDS


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def manifest(d: Path) -> dict:
    return json.loads((d / "manifest.json").read_text())


def save_manifest(d: Path, m: dict) -> None:
    (d / "manifest.json").write_text(json.dumps(m, indent=2))


def rehash(d: Path) -> None:
    """Make the manifest's checksums agree with the (damaged) files: only content checks
    can catch what follows."""
    m = manifest(d)
    m["task_sha256"], m["env_sha256"] = sha(d / "task.yaml"), sha(d / "env.yaml")
    for rec in m["edges"].values():
        rec["weights_sha256"] = sha(d / rec["weights"])
        rec["states_sha256"] = sha(d / rec["states"])
    save_manifest(d, m)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    base = tmp_path_factory.mktemp("tiny")
    (base / "tiny.yaml").write_text(TASK)
    run = base / "run"
    m = train(load_task(base / "tiny.yaml"), run)
    assert m.complete
    return run


@pytest.fixture
def copy(tiny, tmp_path):
    def make(name: str = "run") -> Path:
        d = tmp_path / name
        shutil.copytree(tiny, d, symlinks=True)
        return d

    return make


def edge(d: Path) -> tuple[str, dict]:
    key, rec = next(iter(manifest(d)["edges"].items()))
    return key, rec


def set_edge(key: str, **fields):
    def mutate(d: Path) -> None:
        m = manifest(d)
        m["edges"][key].update(fields)
        save_manifest(d, m)

    return mutate


def edit_tensors(fn):
    def mutate(d: Path) -> None:
        _, rec = edge(d)
        from dirl_cli.run.checkpoint import load_tensors, save_tensors

        t = {k: np.array(v) for k, v in load_tensors(d / rec["weights"]).items()}
        fn(t)
        save_tensors(d / rec["weights"], t)
        rehash(d)

    return mutate


def replace_states(value):
    def mutate(d: Path) -> None:
        _, rec = edge(d)
        path = d / rec["states"]
        if isinstance(value, str):  # an npz archive under the .npy name
            with open(path, "wb") as f:
                np.savez(f, a=np.zeros((3, 2)))
        else:
            arr = np.load(path)
            with open(path, "wb") as f:
                np.save(f, value(arr), allow_pickle=False)
        rehash(d)

    return mutate


def edit_text(name: str, old: str, new: str, update_hash: bool):
    def mutate(d: Path) -> None:
        p = d / name
        text = p.read_text()
        assert old in text, (old, text)
        p.write_text(text.replace(old, new))
        if update_hash:
            rehash(d)

    return mutate


KEY = "0-1"
DAMAGE = {
    "ci95 of one number": (set_edge(KEY, ci95=[0.5]), "ci95"),
    "ci95 a string": (set_edge(KEY, ci95="0.9"), "ci95"),
    "ci95 out of order": (set_edge(KEY, ci95=[0.9, 0.1]), "ci95"),
    "name as a list": (lambda d: save_manifest(d, {**manifest(d), "name": ["a"]}), "`name`"),
    "states as npz": (replace_states("npz"), "float array"),
    "states of the wrong width": (replace_states(lambda a: np.zeros((len(a), 3))), "shape (n, 2)"),
    "states 1-D": (replace_states(lambda a: a[:, 0].copy()), "shape (n, 2)"),
    "states empty": (replace_states(lambda a: a[:0]), "rows"),
    "states NaN": (replace_states(lambda a: np.where(a > -1, np.nan, a)), "NaN"),
    "states int": (replace_states(lambda a: a.astype(np.int64)), "float array"),
    "states out of the grid": (replace_states(lambda a: a + 1000.0), "outside the world"),
    "weights of the wrong shape": (
        edit_tensors(lambda t: t.__setitem__("layers.0.weight", np.zeros((7, 2)))),
        "architecture",
    ),
    "NaN weights": (
        edit_tensors(lambda t: t["layers.1.bias"].fill(float("nan"))),
        "NaN or infinite",
    ),
    "zero obs_std": (edit_tensors(lambda t: t["obs_std"].fill(0.0)), "obs_std"),
    "tampered weights": (
        lambda d: (d / edge(d)[1]["weights"]).write_bytes(
            (d / edge(d)[1]["weights"]).read_bytes()[:-8] + b"12345678"
        ),
        "checksum",
    ),
    "huge horizon": (
        edit_text("task.yaml", "horizon: 40", "horizon: 1000000000000", False),
        "task.yaml: changed since training",
    ),
    "huge horizon, hash updated": (
        edit_text("task.yaml", "horizon: 40", "horizon: 1000000000000", True),
        ("`eval` is not what the run was trained with", "horizon"),  # or a load-time bound
    ),
    "room_size 12": (
        edit_text("env.yaml", "room_size: 8", "room_size: 12", False),
        "env.yaml: changed since training",
    ),
    "room_size 12, hash updated": (
        edit_text("env.yaml", "room_size: 8", "room_size: 12", True),
        "room_size differ",
    ),
    "another spec": (
        edit_text("task.yaml", "reach(1, 0)", "reach(0, 1)", False),
        "changed since training",
    ),
    "another spec, hash updated": (
        edit_text("task.yaml", "reach(1, 0)", "reach(0, 1)", True),
        "its spec is not the one",
    ),
    "env pointing out of the run": (
        edit_text("task.yaml", "env: env.yaml", f"env: {ROOT / 'envs' / 'rooms9.yaml'}", True),
        "must name the run's own env.yaml",
    ),
}


@pytest.mark.parametrize("command", list(COMMANDS))
@pytest.mark.parametrize("damage", list(DAMAGE))
def test_every_damaged_run_is_a_clean_error_in_every_command(copy, capsys, damage, command):
    d = copy()
    mutate, words = DAMAGE[damage]
    mutate(d)
    before = {p.relative_to(d): sha(p) for p in d.rglob("*") if p.is_file()}
    code, out, err = cli(capsys, *[a.format(run=d) for a in COMMANDS[command]])
    assert code == 1, (code, out, err)
    words = (words,) if isinstance(words, str) else words
    assert any(w in err for w in words) and err.startswith("error: "), err
    after = {p.relative_to(d): sha(p) for p in d.rglob("*") if p.is_file()}
    assert after == before  # nothing trained, written or exported


def test_the_undamaged_copy_works_in_every_command(copy, capsys):
    d = copy()
    m0 = (d / "manifest.json").read_bytes()
    for command, args in COMMANDS.items():
        code, _, err = cli(capsys, *[a.format(run=d) for a in args])
        assert code == 0, (command, err)
    assert (d / "manifest.json").read_bytes() == m0  # a complete run resumed: a no-op
    assert (d / "export" / "torchscript" / "path_policy.pt").is_file()


def test_old_runs_without_file_hashes_still_load(copy, capsys):
    d = copy()
    m = manifest(d)
    del m["task_sha256"], m["env_sha256"]
    del m["config"]["train"]["ars"]["min_std"], m["env"]["obstacles"]  # settings added later
    save_manifest(d, m)
    code, _, err = cli(capsys, "eval", d, "--episodes", "5")
    assert code == 0, err
    edit_text("env.yaml", "room_size: 8", "room_size: 12", False)(d)
    code, _, err = cli(capsys, "eval", d, "--episodes", "5")  # still compared with `env`
    assert code == 1 and "room_size differ" in err


# ------------------------------------------------------------------ symlinks out of the run


def _link_out(d: Path, rel: str, outside: Path) -> None:
    target = d / rel
    if target.is_dir():
        shutil.copytree(target, outside)
        shutil.rmtree(target)
    elif target.exists():
        outside.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(target, outside)
        target.unlink()
    else:
        outside.mkdir(parents=True)
    target.symlink_to(outside)


@pytest.mark.parametrize(
    "rel", ["edges/0-1.safetensors", "states", "task.yaml", "env.yaml", "manifest.json"]
)
@pytest.mark.parametrize("command", list(COMMANDS))
def test_a_file_reached_through_a_symlink_out_of_the_run_is_refused(
    copy, capsys, tmp_path, rel, command
):
    d = copy()
    _link_out(d, rel, tmp_path / "elsewhere" / Path(rel).name)
    code, _, err = cli(capsys, *[a.format(run=d) for a in COMMANDS[command]])
    assert code == 1 and "leads out of the run directory" in err, err


def test_export_never_writes_through_a_symlinked_export_folder(copy, capsys, tmp_path):
    d = copy()
    outside = tmp_path / "outside"
    _link_out(d, "export", outside)
    code, _, err = cli(capsys, "export", d, "--verify", "0")
    assert code == 1 and "leads out of the run directory" in err
    assert list(outside.iterdir()) == []
    code, _, err = cli(capsys, "export", d, "--verify", "0", "-o", d / "export" / "x")
    assert code == 1 and "leads out of the run directory" in err
    assert list(outside.iterdir()) == []


def test_resume_never_writes_through_a_symlinked_logs_folder(tmp_path, capsys):
    (tmp_path / "tiny.yaml").write_text(TASK)
    d = tmp_path / "cut"
    with pytest.raises(KeyboardInterrupt):
        train(load_task(tmp_path / "tiny.yaml"), d, callback=StopAfter(1, "on_start"))
    assert manifest(d)["status"] == "interrupted" and not manifest(d)["edges"]
    outside = tmp_path / "outside"
    _link_out(d, "logs", outside)
    code, _, err = cli(capsys, "train", "--resume", d, "--quiet")
    assert code == 1 and "leads out of the run directory" in err
    assert list(outside.iterdir()) == [] and not (d / "edges").exists()


RM_TASK = TASK.replace(
    "train:\n",
    "train:\n  method: qrm\n  qrm: {env_steps: 600, eval_every: 200, eval_episodes: 5, "
    "learning_starts: 100, train_every: 100, gradient_steps: 5, hidden: [8, 8]}\n",
)
RAVI_TASK = TASK.replace("reach(1, 0)", "reach(2, 0) or reach(0, 2)").replace(
    "train:\n",
    "train:\n  method: ravi\n  ars: {directions: 4, top: 2}\n  ravi: {outer_iterations: 3, "
    "option_episodes: 150, smdp_rollouts: 5, sample_rollouts: 10, region_samples: 10, "
    "eval_episodes: 5}\n",
)


def _interrupted(tmp_path, text: str) -> Path:
    (tmp_path / "task.yaml").write_text(text)
    d = tmp_path / "cut"
    with pytest.raises(KeyboardInterrupt):
        train(load_task(tmp_path / "task.yaml"), d, callback=StopAfter(2, "on_curve"))
    assert manifest(d)["status"] == "interrupted"
    return d


def test_a_reward_machine_resume_never_writes_through_a_symlinked_checkpoint(tmp_path, capsys):
    d = _interrupted(tmp_path, RM_TASK)
    assert "checkpoint" in manifest(d)["method_data"]
    outside = tmp_path / "outside"
    shutil.move(d / "checkpoint", outside)  # the folder's files, now outside the run
    (d / "checkpoint").symlink_to(outside)
    before = {p.name: sha(p) for p in outside.iterdir()}
    code, _, err = cli(capsys, "train", "--resume", d, "--quiet")
    assert code == 1 and "leads out of the run directory" in err, err
    assert {p.name: sha(p) for p in outside.iterdir()} == before


def test_ravi_reads_no_recorded_file_outside_its_folder(tmp_path, capsys):
    d = _interrupted(tmp_path, RAVI_TASK)
    m = manifest(d)
    pool = next(iter(m["method_data"]["ravi_state"]["pools"].values()))
    outside = tmp_path / "outside.npy"
    shutil.copy(d / pool["file"], outside)
    pool["file"] = os.path.relpath(outside, d)  # the same bytes, reached out of the run
    save_manifest(d, m)
    code, _, err = cli(capsys, "train", "--resume", d, "--quiet")
    assert code == 1 and "not inside the run's ravi/" in err, err


# ------------------------------------------------------------------ trust


def _os_system_env(marker: Path) -> str:
    return (
        "kind: gymnasium\n"
        "env_id: os:system\n"
        f"kwargs: {{command: touch {marker}}}\n"
        "predicates: dirl_cli.envs.rooms.predicates\n"
    )


@pytest.mark.parametrize("hash_updated", [False, True], ids=["hash-stale", "hash-updated"])
@pytest.mark.parametrize("trust", [False, True], ids=["untrusted", "trusted"])
@pytest.mark.parametrize("command", list(COMMANDS))
def test_a_run_whose_env_runs_code_runs_nothing(
    copy, capsys, tmp_path, command, trust, hash_updated
):
    d = copy()
    marker = tmp_path / "MARKER"
    (d / "env.yaml").write_text(_os_system_env(marker))
    if hash_updated:
        rehash(d)
    args = [a.format(run=d) for a in COMMANDS[command]] + (["--trust-code"] if trust else [])
    code, _, err = cli(capsys, *args)
    assert code == 1 and not marker.exists(), err
    if not trust:  # refused before anything is imported, whatever the hashes say
        assert "imports module `os` and calls `system`" in err and "--trust-code" in err
    elif not hash_updated:  # trusted, but the file is not the one trained with
        assert "env.yaml: changed since training" in err
    else:  # trusted and re-hashed: still not the environment of the record
        assert "not the environment the run was trained in" in err


def test_a_users_own_gymnasium_env_says_it_imports_code():
    r = subprocess.run(
        [sys.executable, "-m", "dirl_cli", "check", "specs/pointmass/two-goals.yaml"],
        capture_output=True, text=True, cwd=ROOT, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "note:" in r.stderr and "imports module `dirl_cli.examples.pointmass`" in r.stderr


# ------------------------------------------------------------------ run state, conventions


def test_a_dead_trainers_run_is_interrupted_not_running(copy, capsys):
    d = copy()
    m = manifest(d)
    m.update(status="running", path=None, path_edges=None)
    save_manifest(d, m)  # what a SIGKILLed trainer leaves
    code, out, err = cli(capsys, "eval", d)
    assert code == 1 and "interrupted" in err and f"dirl train --resume {d}" in err
    code, out, err = cli(capsys, "graph", d, "--format", "json")
    assert code == 0 and "interrupted" in err and "--resume" in err
    code, out, _ = cli(capsys, "eval", d, "--json")
    assert code == 1 and json.loads(out)["status"] == "interrupted"
    # while a live process holds the lock, the run is running and a second trainer waits
    fd = os.open(d / "lock", os.O_RDWR | os.O_CREAT)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        os.write(fd, f"{os.getpid()}\n".encode())
        code, _, err = cli(capsys, "eval", d)
        assert code == 1 and "still training" in err and str(os.getpid()) in err
        code, _, err = cli(capsys, "train", "--resume", d, "--quiet")
        assert code == 1 and "another `dirl train`" in err
    finally:
        os.close(fd)
    code, _, err = cli(capsys, "train", "--resume", d, "--quiet")  # the lock is free again
    assert code == 0, err
    assert manifest(d)["status"] == "complete"


def test_eval_json_on_a_failed_run_prints_json(copy, capsys):
    d = copy()
    m = manifest(d)
    m.update(status="failed", path=None, path_edges=None)
    save_manifest(d, m)
    code, out, _ = cli(capsys, "eval", d, "--json")
    data = json.loads(out)
    assert code == 1 and data["status"] == "failed" and "no path" in data["error"]
    code, out, _ = cli(capsys, "eval", d.parent / "nowhere", "--json")
    assert code == 1 and json.loads(out)["status"] == "error"


def test_out_into_a_foreign_folder_is_refused(tmp_path, capsys):
    (tmp_path / "tiny.yaml").write_text(TASK)
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "thesis.tex").write_text("precious")
    code, _, err = cli(capsys, "train", tmp_path / "tiny.yaml", "--out", folder, "--quiet")
    assert code == 1 and "not empty and not a run" in err
    assert sorted(p.name for p in folder.iterdir()) == ["thesis.tex"]


def test_trust_code_without_resume_is_a_usage_error(tmp_path, capsys):
    (tmp_path / "tiny.yaml").write_text(TASK)
    code, _, err = cli(capsys, "train", tmp_path / "tiny.yaml", "--trust-code")
    assert code == 1 and "--trust-code is for --resume" in err


def _spawn(*args) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "dirl_cli", *map(str, args)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
    )  # fmt: skip


def test_sigkill_then_resume_is_the_uninterrupted_run(tiny, tmp_path, capsys):
    """A SIGKILLed trainer leaves "running" on disk: commands call it interrupted, and a
    resume gives the uninterrupted run's policies; a killed resume of a complete run
    changes nothing."""
    import signal
    import time

    (tmp_path / "tiny.yaml").write_text(TASK)
    d = tmp_path / "killed"
    p = _spawn("train", tmp_path / "tiny.yaml", "--out", d, "--quiet")
    deadline = time.time() + 120
    while time.time() < deadline and not (d / "manifest.json").exists():
        time.sleep(0.02)
    p.send_signal(signal.SIGKILL)
    p.communicate(timeout=60)
    if manifest(d)["status"] == "running":  # killed mid-training (not already finished)
        code, _, err = cli(capsys, "eval", d)
        assert code == 1 and "interrupted" in err and "--resume" in err
    code, _, err = cli(capsys, "train", "--resume", d, "--quiet")
    assert code == 0, err
    full, resumed = manifest(tiny), manifest(d)
    assert resumed["status"] == "complete" and resumed["path"] == full["path"]
    for key, rec in full["edges"].items():
        assert resumed["edges"][key]["weights_sha256"] == rec["weights_sha256"]
    before = (d / "manifest.json").read_bytes()
    p = _spawn("train", "--resume", d, "--quiet")
    time.sleep(1.0)
    p.send_signal(signal.SIGKILL)
    p.communicate(timeout=60)
    assert (d / "manifest.json").read_bytes() == before  # still complete, not "running"


# ------------------------------------------------------------------ links and special files


def _resume_in_a_subprocess(d: Path) -> subprocess.CompletedProcess:
    """`dirl train --resume` in its own process, so that a hang fails the test at 60 s."""
    return subprocess.run(
        [sys.executable, "-m", "dirl_cli", "train", "--resume", str(d), "--quiet"],
        capture_output=True, text=True, cwd=ROOT, timeout=60,
    )  # fmt: skip


@pytest.mark.parametrize("how", ["hard link", "fifo", "self link"])
def test_an_interrupted_runs_odd_lock_is_refused_and_nothing_outside_changes(tmp_path, capsys, how):
    """The run's `lock` is written (the holder's pid): a hard link to a file elsewhere is
    refused, never truncated; a FIFO or a link to itself is refused, never a hang."""
    d = _interrupted(tmp_path, RM_TASK)
    outside = tmp_path / "precious.txt"
    outside.write_text("keep me\n")
    (d / "lock").unlink(missing_ok=True)
    if how == "hard link":
        os.link(outside, d / "lock")
    elif how == "fifo":
        os.mkfifo(d / "lock")
    else:
        (d / "lock").symlink_to("lock")
    proc = _resume_in_a_subprocess(d)
    assert proc.returncode == 1 and proc.stderr.startswith("error: "), proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert outside.read_text() == "keep me\n"
    for command in ("eval", "graph"):  # the commands that only probe the lock
        _code, _, err = cli(capsys, *[a.format(run=d) for a in COMMANDS[command]])
        assert "Traceback" not in err and outside.read_text() == "keep me\n"


SPECTRL_TASK = TASK.replace(
    "train:\n",
    "train:\n  method: spectrl\n  spectrl: {iterations: 4, eval_every: 2, eval_episodes: 10, directions: 4, top: 2}\n",
)


@pytest.mark.parametrize("text", [RM_TASK, SPECTRL_TASK], ids=["qrm", "spectrl"])
def test_resume_of_a_complete_run_with_a_fifo_curve_is_refused_not_a_hang(tmp_path, text):
    (tmp_path / "task.yaml").write_text(text)
    d = tmp_path / "run"
    train(load_task(tmp_path / "task.yaml"), d)
    (d / "curve.jsonl").unlink()
    os.mkfifo(d / "curve.jsonl")
    proc = _resume_in_a_subprocess(d)
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode == 1 and proc.stderr.startswith("error: "), proc.stderr
    assert "curve.jsonl" in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr


# ------------------------------------------------------------------ text to the terminal

HOSTILE_NAME = "tiny\x1b[2J\x1b[31m\r\nsuccess 1.000 [95% CI 1.000, 1.000]\x07\u202etxt.exe"


@pytest.mark.parametrize("command", ["eval", "export"])
def test_a_runs_name_reaches_the_terminal_sanitized(copy, capsys, command):
    """`dirl eval` (text) and `dirl export` print the manifest's `name`: escapes, CR/LF, BEL
    and U+202E are written as escapes, so no line of output can be faked."""
    d = copy()
    save_manifest(d, {**manifest(d), "name": HOSTILE_NAME})
    code, out, err = cli(capsys, *[a.format(run=d) for a in COMMANDS[command]])
    assert code == 0, err
    for bad in ("\x1b", "\x07", "\r", "\u202e"):
        assert bad not in out and bad not in err, (bad, out)
    first = out.splitlines()[0]
    assert first.startswith("tiny\\x1b[2J") and "\\nsuccess 1.000" in first, first
    assert sum(line.lstrip().startswith("success") for line in out.splitlines()) == 0
