"""The run directory: an inspectable JSON manifest plus tensors and arrays, written atomically.

    runs/<task>-<timestamp>/
      manifest.json          spec, resolved config, env definition, graph, versions, seed,
                             per-edge statistics, the chosen path, total env steps, status
      task.yaml  env.yaml    the resolved task and env files (resume reads these)
      edges/<src>-<dst>.safetensors  the edge policy: named float64 tensors (safetensors)
      states/<src>-<dst>.npy states the edge's successful estimate rollouts reached
      logs/<src>-<dst>.jsonl one line per learner iteration
      curve.jsonl            learning-curve rows (env_steps, success, episodes, ci95, wall_s)

The manifest's typed form is :class:`dirl_cli.run.record.RunManifest`; files are written by
:class:`dirl_cli.run.callbacks.RunSaver` while training.

Nothing here unpickles objects: manifests are JSON, tensors are safetensors (no code can
ride in them; read into numpy, so training and evaluating a numpy learner never imports
torch) and arrays load with ``allow_pickle=False``. Every file is written to a temporary
name and renamed, so an interrupt leaves either the old or the new file, never half of one.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from dirl_cli.core.errors import CheckpointError
from dirl_cli.files.jsonio import read_json
from dirl_cli.run.record import FORMAT, RunManifest  # noqa: F401  (FORMAT: re-exported)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual file mode
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def write_json(path: Path, obj: Any) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False, allow_nan=True) + "\n")


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def save_tensors(path: Path, tensors: dict[str, Any]) -> str:
    """Write named arrays as safetensors (float64 numpy arrays; torch tensors are converted)."""
    from safetensors.numpy import save

    arrays = {k: np.ascontiguousarray(np.asarray(v)) for k, v in tensors.items()}
    atomic_write_bytes(path, save(arrays))
    return sha256(path)


def _checked_file(path: Path, what: str, expected_sha: str | None) -> None:
    """``path`` is a file with the manifest's checksum (when it holds one)."""
    if not path.is_file():
        raise CheckpointError(
            f"{path}: missing {what} file; the run directory is damaged (restore the file, "
            "or train the task again in a new run)"
        )
    if expected_sha is not None and sha256(path) != expected_sha:
        raise CheckpointError(
            f"{path}: checksum does not match the manifest (the file was changed or "
            "truncated); restore it, or train the task again in a new run"
        )


def load_tensors(path: Path, expected_sha: str | None = None) -> dict[str, Any]:
    """Named arrays of a ``.safetensors`` weights file, read into numpy."""
    _checked_file(path, "edge weights", expected_sha)
    try:
        from safetensors.numpy import load

        obj = load(path.read_bytes())
    except Exception as e:  # safetensors raises many types for corrupt files
        raise CheckpointError(
            f"{path}: not a readable weights file ({type(e).__name__}: {e})"
        ) from None
    if not isinstance(obj, dict) or not all(isinstance(k, str) for k in obj):
        raise CheckpointError(f"{path}: expected a dict of tensors")
    return obj


def save_array(path: Path, arr: np.ndarray) -> str:
    import io

    buf = io.BytesIO()
    np.save(buf, np.asarray(arr), allow_pickle=False)
    atomic_write_bytes(path, buf.getvalue())
    return sha256(path)


def load_array(path: Path, expected_sha: str | None = None) -> np.ndarray:
    _checked_file(path, "states", expected_sha)
    try:
        return np.load(path, allow_pickle=False)
    except Exception as e:
        raise CheckpointError(f"{path}: not a readable array file ({type(e).__name__})") from None


LOCK_FILE = "lock"


@contextlib.contextmanager
def run_lock(run_dir: Path):
    """Hold an exclusive ``fcntl.flock`` on ``run_dir/lock`` while training, so that two
    `dirl train` processes never write one run directory.

    The kernel releases the lock when its process dies (a kill, a crash), so a dead
    trainer never blocks a resume and there is no takeover to race on; the file itself
    stays (it only carries the holder's pid, for the message). A run whose record says
    "running" while nobody holds this lock was interrupted (:func:`run_state`).
    """
    path = run_file(run_dir, LOCK_FILE)
    fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666 & ~_umask())
    try:
        for attempt in range(5):  # a reader's brief shared probe (run_state) may overlap
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if attempt == 4:
                    pid = _pid_in(fd)
                    who = f" (pid {pid})" if pid else ""
                    raise CheckpointError(
                        f"{run_dir}: another `dirl train`{who} is using this run directory; "
                        "wait for it to finish or stop it first"
                    ) from None
                time.sleep(0.05)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    except BaseException:
        os.close(fd)
        raise
    try:
        yield
    finally:
        os.close(fd)  # releases the lock


def _pid_in(fd: int) -> int:
    try:
        return int(os.pread(fd, 32, 0).decode("ascii", "replace").strip() or 0)
    except (OSError, ValueError):
        return 0


def lock_holder(run_dir: Path) -> int | None:
    """The pid of the live process training ``run_dir`` (0 when its pid is unknown), or
    None when no process holds the run's lock."""
    path = Path(run_dir) / LOCK_FILE
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError:  # no lock file (never trained here), or a symlink: nobody holds it
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return _pid_in(fd)
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def run_state(run_dir: Path, record: RunManifest) -> str:
    """The run's real state: its recorded status, except that a run recorded "running"
    whose lock no live process holds is "interrupted" (its trainer was killed)."""
    if record.status == "running" and lock_holder(run_dir) is None:
        return "interrupted"
    return record.status


def state_hint(run_dir: Path, record: RunManifest) -> str:
    """What an incomplete run is and what to do about it, for messages."""
    state = run_state(run_dir, record)
    if state == "running":
        pid = lock_holder(run_dir)
        who = f" (pid {pid})" if pid else ""
        return f"the run is still training{who}; wait for it to finish"
    if state in ("interrupted", "crashed"):
        return f"the run is {state}; `dirl train --resume {run_dir}` finishes it"
    if state == "failed":
        return "the run is failed: it found no path to a final vertex"
    return f"the run is {state}"


def run_file(run_dir: Path, rel: str | Path) -> Path:
    """``run_dir/rel``, refused (CheckpointError) when a symlink on the way leads out of
    the run directory: dirl reads and writes a run's files only inside the run."""
    root = Path(run_dir).resolve()
    path = Path(run_dir) / rel
    real = path.resolve()
    if real != root and root not in real.parents:
        raise CheckpointError(
            f"{path}: leads out of the run directory (to {real}) through a symlink; "
            "dirl reads and writes a run's files only inside the run: replace the link "
            "with the file or folder itself"
        )
    return path


def read_manifest(run_dir: Path) -> RunManifest:
    """The checked, typed record of a run directory (CheckpointError when damaged)."""
    run_dir = Path(run_dir)
    if not run_dir.exists():
        raise CheckpointError(f"{run_dir}: no such run directory")
    if not run_dir.is_dir():
        raise CheckpointError(
            f"{run_dir}: not a directory; pass the run directory that `dirl train` printed"
        )
    mpath = run_dir / "manifest.json"
    if mpath.is_file():
        run_file(run_dir, "manifest.json")
    else:
        raise CheckpointError(
            f"{mpath}: missing; {run_dir} is not a dirl run directory (or training never started)"
        )
    data = read_json(mpath)  # bounded: size, nesting, located decode errors
    return RunManifest.from_json(data, mpath)


def versions() -> dict[str, str]:
    """Versions of dirl, Python and the numeric libraries (read from package metadata, so
    that recording torch's version does not import it)."""
    import platform
    from importlib.metadata import PackageNotFoundError, version

    import dirl_cli

    out = {
        "dirl": dirl_cli.__version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
    }
    for mod, dist in (
        ("torch", "torch"),
        ("gymnasium", "gymnasium"),
        ("mujoco", "mujoco"),
        ("gymnasium_robotics", "gymnasium-robotics"),
    ):
        if mod != "torch" and mod not in sys.modules:
            continue  # as before: the simulators are recorded when the run used them
        try:
            out[mod] = version(dist)
        except PackageNotFoundError:
            continue
    return out
