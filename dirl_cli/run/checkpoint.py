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
import errno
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
    """SHA-256 of the regular file ``path`` (a FIFO or device: an OSError, never a hang)."""
    from dirl_cli.files import safeio

    with safeio.opened(path) as f:
        return _sha256_of(f)


def _sha256_of(f: Any) -> str:
    h = hashlib.sha256()
    f.seek(0)
    for chunk in iter(lambda: f.read(1 << 20), b""):
        h.update(chunk)
    return h.hexdigest()


MAX_DATA_BYTES = 2 * 1024**3
"""Largest tensor or array file read from a run or a store (``limits.ARRAY_BUDGET``)."""
MAX_HEADER_BYTES = 16 * 1024 * 1024
"""Largest safetensors header (a policy's is a few hundred bytes)."""
_ST_ITEM = {
    "F64": 8, "F32": 4, "F16": 2, "BF16": 2, "I64": 8, "I32": 4, "I16": 2, "I8": 1,
    "U64": 8, "U32": 4, "U16": 2, "U8": 1, "BOOL": 1,
}  # fmt: skip
_DAMAGED = "the run directory or store record is damaged (restore the file, or train again)"


def _open_data(path: Path, what: str) -> Any:
    """The regular file ``path`` opened for reading, at most :data:`MAX_DATA_BYTES`."""
    from dirl_cli.files import safeio

    try:
        return os.fdopen(safeio.open_regular(path, MAX_DATA_BYTES), "rb")
    except FileNotFoundError:
        raise CheckpointError(
            f"{path}: missing {what} file; the run directory is damaged (restore the "
            "file, or train the task again in a new run)"
        ) from None
    except (OSError, ValueError) as e:
        raise CheckpointError(
            f"{path}: not a readable {what} file ({getattr(e, 'strerror', None) or e}); {_DAMAGED}"
        ) from None


def _check_sha(f: Any, path: Path, expected_sha: str | None) -> None:
    if expected_sha is not None and _sha256_of(f) != expected_sha:
        raise CheckpointError(
            f"{path}: checksum does not match the manifest (the file was changed or "
            "truncated); restore it, or train the task again in a new run"
        )


def _ints(v: Any) -> bool:
    """A list of non-negative integers below 2**62 (a header's shape or offsets)."""
    return isinstance(v, list) and all(
        isinstance(x, int) and not isinstance(x, bool) and 0 <= x < 1 << 62 for x in v
    )


def tensor_header(f: Any, path: Path) -> dict[str, tuple[str, tuple[int, ...]]]:
    """The (dtype, shape) of every tensor of the open safetensors file ``f``, read from its
    header alone and checked to account for the file's size exactly (no data byte read)."""
    size = os.fstat(f.fileno()).st_size

    def bad(why: str) -> CheckpointError:
        return CheckpointError(f"{path}: not a safetensors file ({why}); {_DAMAGED}")

    f.seek(0)
    head = f.read(8)
    if len(head) < 8:
        raise bad("shorter than its 8-byte header length")
    n = int.from_bytes(head, "little")
    if n > MAX_HEADER_BYTES or 8 + n > size:
        raise bad(f"a header of {n:,} bytes in a file of {size:,}")
    try:
        meta = json.loads(f.read(n).decode("utf-8"))
    except (ValueError, RecursionError):
        raise bad("its header is not JSON") from None
    if not isinstance(meta, dict):
        raise bad("its header is not a JSON object")
    out: dict[str, tuple[str, tuple[int, ...]]] = {}
    spans = []
    for name, entry in meta.items():
        if name == "__metadata__":
            continue
        if not isinstance(entry, dict):
            raise bad(f"`{name}` has no dtype, shape and offsets")
        dtype, shape, offs = entry.get("dtype"), entry.get("shape"), entry.get("data_offsets")
        if dtype not in _ST_ITEM or not _ints(shape) or not _ints(offs) or len(offs) != 2:
            raise bad(f"`{name}` has no dtype, shape and offsets")
        count = 1
        for d in shape:
            count *= d
        if offs[1] - offs[0] != count * _ST_ITEM[dtype]:
            raise bad(f"`{name}`'s offsets do not hold its shape {shape}")
        spans.append(tuple(offs))
        out[name] = (dtype, tuple(shape))
    pos = 0
    for lo, hi in sorted(spans):
        if lo != pos:
            raise bad("its tensors do not lie end to end")
        pos = hi
    if 8 + n + pos != size:
        raise bad(f"its header accounts for {8 + n + pos:,} bytes, the file has {size:,}")
    return out


def _check_shapes(path: Path, header: dict, shapes: dict[str, tuple[int, ...]]) -> None:
    """The header's tensors are exactly ``shapes``' names and shapes, in float32/64."""
    if sorted(header) != sorted(shapes):
        raise CheckpointError(
            f"{path}: weights do not fit the recorded architecture (tensors "
            f"{', '.join(sorted(header))[:200]}; expected {', '.join(sorted(shapes))})"
        )
    for name, want in shapes.items():
        dtype, got = header[name]
        if tuple(got) != tuple(want) or dtype not in ("F32", "F64"):
            raise CheckpointError(
                f"{path}: weights do not fit the recorded architecture (`{name}` is "
                f"{dtype}{list(got)}, expected float64{list(want)})"
            )


def save_tensors(path: Path, tensors: dict[str, Any]) -> str:
    """Write named arrays as safetensors (float64 numpy arrays; torch tensors are converted)."""
    from safetensors.numpy import save

    arrays = {k: np.ascontiguousarray(np.asarray(v)) for k, v in tensors.items()}
    atomic_write_bytes(path, save(arrays))
    return sha256(path)


def load_tensors(
    path: Path, expected_sha: str | None = None, shapes: dict[str, tuple[int, ...]] | None = None
) -> dict[str, Any]:
    """Named arrays of a ``.safetensors`` weights file, read into numpy. A regular file of at most :data:`MAX_DATA_BYTES`, whose safetensors header is checked
    against its size (and against ``shapes`` when given) before a data byte is read or the
    file hashed."""
    if path.suffix == ".pt":  # torch's pickle format: never unpickled here
        raise CheckpointError(
            f"{path}: not a readable weights file (dirl reads safetensors only, never a pickled "
            "torch .pt); train the task again in a new run"
        )
    f = _open_data(path, "edge weights")
    try:
        size = os.fstat(f.fileno()).st_size
        header = tensor_header(f, path)
        if shapes is not None:
            _check_shapes(path, header, shapes)
        _check_sha(f, path, expected_sha)
        f.seek(0)
        raw = f.read(size + 1)
    finally:
        f.close()
    if len(raw) != size:
        raise CheckpointError(f"{path}: changed while it was read; {_DAMAGED}")
    try:
        from safetensors.numpy import load

        obj = load(raw)
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as e:  # safetensors raises many types (a Rust panic too)
        raise CheckpointError(
            f"{path}: not a readable weights file ({type(e).__name__}: {str(e)[:200]})"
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


def array_header(f: Any, path: Path) -> tuple[tuple[int, ...], np.dtype]:
    """The shape and dtype of the open ``.npy`` file ``f``, from its header alone, checked to
    be numbers that account for the file's size exactly (``f`` is left at the data)."""
    size = os.fstat(f.fileno()).st_size
    f.seek(0)
    try:
        version = np.lib.format.read_magic(f)
        read = (
            np.lib.format.read_array_header_1_0
            if version == (1, 0)
            else np.lib.format.read_array_header_2_0
        )
        shape, _fortran, dtype = read(f)
    except Exception as e:  # numpy raises ValueError and others for a broken header
        raise CheckpointError(
            f"{path}: not a .npy float array file ({type(e).__name__}); {_DAMAGED}"
        ) from None
    if dtype.hasobject or dtype.itemsize == 0:
        raise CheckpointError(f"{path}: not an array of numbers ({dtype}); {_DAMAGED}")
    count = 1
    for d in shape:
        count *= d
    if f.tell() + count * dtype.itemsize != size:
        raise CheckpointError(
            f"{path}: its header says {dtype}{list(shape)} ({count * dtype.itemsize:,} "
            f"bytes of data), the file has {size - f.tell():,}; {_DAMAGED}"
        )
    return tuple(shape), dtype


def load_array(
    path: Path, expected_sha: str | None = None, rows: int | None = None, cols: int | None = None
) -> np.ndarray:
    """The array of a ``.npy`` file without pickles: a regular file of at most
    :data:`MAX_DATA_BYTES` whose header (a numeric dtype, a shape that accounts for the
    file's size, ``rows`` x ``cols`` when given) is checked before a data byte is read or
    the file hashed."""
    f = _open_data(path, "states")
    try:
        shape, _dtype = array_header(f, path)
        if rows is not None and (len(shape) < 1 or shape[0] != rows):
            raise CheckpointError(
                f"{path}: {shape[0] if shape else 0} rows, but the record says {rows}; {_DAMAGED}"
            )
        if cols is not None and (len(shape) != 2 or shape[1] != cols):
            raise CheckpointError(
                f"{path}: must have shape (n, {cols}), got {tuple(shape)}; {_DAMAGED}"
            )
        _check_sha(f, path, expected_sha)
        f.seek(0)
        try:
            return np.load(f, allow_pickle=False)
        except Exception as e:
            raise CheckpointError(
                f"{path}: not a readable array file ({type(e).__name__})"
            ) from None
    finally:
        f.close()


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
    from dirl_cli.files import safeio

    path = run_file(run_dir, LOCK_FILE)
    try:
        fd = safeio.open_lock(path, 0o666 & ~_umask())
    except OSError as e:
        raise CheckpointError(
            f"{path}: {_lock_problem(e)}; dirl writes its pid into the run's lock, so it "
            "does not open this one: remove it (the run's other files are kept)"
        ) from None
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
        try:
            safeio.write_pid(fd, path)
        except OSError as e:
            raise CheckpointError(f"{path}: {_lock_problem(e)}; remove it") from None
    except BaseException:
        os.close(fd)
        raise
    try:
        yield
    finally:
        os.close(fd)  # releases the lock


def _lock_problem(e: OSError) -> str:
    if e.errno == errno.ELOOP:
        return "a symlink, not a lock file"
    return e.strerror or str(e)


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
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError:  # no lock file (never trained here), or a symlink: nobody holds it
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return _pid_in(fd)
        except OSError:  # not a file a lock can be held on
            return None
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
    path = Path(run_dir) / rel
    try:
        root, real = Path(run_dir).resolve(), path.resolve()
    except (RuntimeError, OSError):  # a symlink loop (a link to itself)
        raise CheckpointError(
            f"{path}: a symlink loop (a link that leads to itself); the run directory is "
            "damaged: replace the link with the file or folder itself"
        ) from None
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
