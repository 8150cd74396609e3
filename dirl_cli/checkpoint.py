"""The run directory: an inspectable JSON manifest plus tensors and arrays, written atomically.

    runs/<task>-<timestamp>/
      manifest.json          spec, resolved config, env definition, graph, versions, seed,
                             per-edge statistics, the chosen path, total env steps, status
      task.yaml  env.yaml    the resolved task and env files (resume reads these)
      edges/<src>-<dst>.safetensors  the edge policy: named float64 tensors (safetensors);
                             runs written before 0.2 hold edges/<src>-<dst>.pt (torch.save)
      states/<src>-<dst>.npy states the edge's successful estimate rollouts reached
      logs/<src>-<dst>.jsonl one line per learner iteration
      curve.jsonl            learning-curve rows (env_steps, success, episodes, ci95, wall_s)

The manifest's typed form is :class:`dirl_cli.record.RunManifest`; files are written by
:class:`dirl_cli.callbacks.RunSaver` while training.

Nothing here unpickles objects: manifests are JSON, tensors are safetensors (no code can
ride in them; read into numpy, so training and evaluating a numpy learner never imports
torch), old ``.pt`` weights load with ``weights_only=True`` and arrays with
``allow_pickle=False``. Every file is written to a temporary name and
renamed, so an interrupt leaves either the old or the new file, never half of one.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from dirl_cli.errors import CheckpointError
from dirl_cli.record import FORMAT, RunManifest  # noqa: F401  (FORMAT: re-exported)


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


def load_tensors(path: Path, expected_sha: str | None = None) -> dict[str, Any]:
    """Named arrays of a weights file: ``.safetensors`` (numpy) or an old ``.pt`` (torch)."""
    if not path.is_file():
        raise CheckpointError(
            f"{path}: missing edge weights file; rerun `dirl train --resume` to retrain it"
        )
    if expected_sha is not None and sha256(path) != expected_sha:
        raise CheckpointError(
            f"{path}: checksum does not match the manifest (the file was changed or truncated)"
        )
    try:
        if path.suffix == ".pt":  # written before safetensors; loading it needs torch
            import torch

            obj = torch.load(path, map_location="cpu", weights_only=True)
        else:
            from safetensors.numpy import load

            obj = load(path.read_bytes())
    except Exception as e:  # torch and safetensors raise many types for corrupt files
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
    if not path.is_file():
        raise CheckpointError(f"{path}: missing states file")
    if expected_sha is not None and sha256(path) != expected_sha:
        raise CheckpointError(
            f"{path}: checksum does not match the manifest (the file was changed or truncated)"
        )
    try:
        return np.load(path, allow_pickle=False)
    except Exception as e:
        raise CheckpointError(f"{path}: not a readable array file ({type(e).__name__})") from None


@contextlib.contextmanager
def run_lock(run_dir: Path):
    """Hold ``run_dir/lock`` (our pid) while training, so two `dirl train` processes never
    write one run directory. A lock left by a dead process (a kill) is taken over."""
    lock = Path(run_dir) / "lock"
    tmp = Path(run_dir) / f".lock.{os.getpid()}"
    tmp.write_text(f"{os.getpid()}\n")
    try:
        for _ in range(2):
            try:
                os.link(tmp, lock)  # atomic: the lock never exists without its pid
                break
            except FileExistsError:
                try:
                    pid = int(lock.read_text().strip() or 0)
                except (OSError, ValueError):
                    pid = 0
                if pid and pid != os.getpid() and _alive(pid):
                    raise CheckpointError(
                        f"{run_dir}: another `dirl train` (pid {pid}) is using this run directory; "
                        f"wait for it or stop it first (if it is gone, delete {lock})"
                    ) from None
                lock.unlink(missing_ok=True)  # stale: its process is gone
    finally:
        tmp.unlink(missing_ok=True)
    try:
        yield
    finally:
        lock.unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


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
    if not mpath.is_file():
        raise CheckpointError(
            f"{mpath}: missing; {run_dir} is not a dirl run directory (or training never started)"
        )
    try:
        data = json.loads(mpath.read_text(encoding="utf-8"))
    except json.JSONDecodeError as e:
        raise CheckpointError(
            f"{mpath}:{e.lineno}:{e.colno}: corrupted manifest ({e.msg})"
        ) from None
    except UnicodeDecodeError:
        raise CheckpointError(f"{mpath}: corrupted manifest (not UTF-8 text)") from None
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
