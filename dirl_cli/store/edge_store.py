"""The edge store: DiRL edge policies kept across runs, addressed by what determines them.

An edge's training depends only on its world, its target and safety predicates, the
states it starts from (the edges on the path that reached them), its learner and train
settings and the seed. :func:`dirl_cli.methods.edges.edge_key` writes those down as one JSON object;
its SHA-256 is the edge's **key**, and the edge's random streams derive from the key
(:func:`key_words`), so the same edge in two specs is trained the same way, and a record
trained by one task is the edge another task needs.

    STORE/
      dirl-edge-store.json           marker: this folder is an edge store (format)
      <k[:2]>/<key>/record.json      estimate, steps, stop, log size, the key's inputs in
                                     clear, sha256 of every file below (written last)
      <k[:2]>/<key>/policy.safetensors   the policy's tensors
      <k[:2]>/<key>/states.npy       the states its estimate rollouts reached
      <k[:2]>/<key>/log.jsonl        one line per learner iteration
      <k[:2]>/<key>.lock             the key's lock (fcntl.flock; held while training)

Consistency (docs/edge-store.md): a record is written into a temporary folder beside it
and renamed into place when complete, so a reader sees a whole record or none; the key's
lock makes two processes that need the same edge train it once (the second waits, then
reads the record). A record is input like a run directory (docs/security.md): JSON read
with bounds, tensors through safetensors and the same content checks, every file's hash
checked, its inputs hashed again to its own name. A damaged or foreign record is refused
with a one-line warning and the edge is trained again (the record replaced).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import shutil
import stat
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from dirl_cli.core.errors import CheckpointError, DirlError
from dirl_cli.run import checkpoint as ck

try:  # POSIX; elsewhere locks are O_EXCL files with a heartbeat
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

FORMAT = "dirl-edge/1"
"""The record format (``record.json``'s ``format``)."""
EDGE_VERSION = 1
"""Bumped whenever training an edge changes (its learner, reward, estimate, random streams):
every key changes with it, so no record of an older dirl is reused."""
MARKER = "dirl-edge-store.json"
ENV_VAR = "DIRL_STORE"
"""Where the default store is (a path), or ``off`` for none."""
OFF = ("", "off", "none", "no", "0", "false")
FILES = ("policy.safetensors", "states.npy", "log.jsonl")
MAX_LOG_BYTES = 64 * 1024 * 1024
MAX_RECORD_BYTES = 16 * 1024 * 1024
"""Largest ``record.json`` read (a record is a few kB: its inputs and counts)."""
STALE_S = 600.0
"""A lock file without fcntl whose holder has not touched it for this long is stale."""
TEMP_GRACE_S = 3600.0
"""``dirl store gc`` leaves temporary folders younger than this (a writer may own them)."""
_FIX = "it is retrained and the record replaced"


def default_dir() -> Path | None:
    """The default store: ``$DIRL_STORE`` (``off``: none), else ``$XDG_CACHE_HOME/dirl/edges``,
    else ``~/.cache/dirl/edges``."""
    env = os.environ.get(ENV_VAR)
    if env is not None:
        return None if env.strip().lower() in OFF else Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    base = Path(xdg) if xdg and os.path.isabs(xdg) else Path.home() / ".cache"
    return base / "dirl" / "edges"


# ------------------------------------------------------------------ keys


def canonical(obj: Any) -> bytes:
    """The one JSON text of ``obj`` that is hashed (sorted keys, no spaces, no NaN)."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def digest(obj: Any) -> str:
    return hashlib.sha256(canonical(obj)).hexdigest()


def key_words(key: str) -> list[int]:
    """The key's first four 32-bit words: the seed material of the edge's random streams."""
    raw = bytes.fromhex(key[:32])
    return [int.from_bytes(raw[i : i + 4], "big") for i in range(0, 16, 4)]


def _module_files(name: str) -> list[Path]:
    """The source files of module ``name`` (all ``.py`` files of a package), found without
    importing anything new: the module is imported by the time a simulator exists."""
    import importlib.util

    mod = sys.modules.get(name)
    origin = getattr(mod, "__file__", None) if mod is not None else None
    if origin is None:
        try:
            spec = importlib.util.find_spec(name) if "." not in name else None
        except (ImportError, ValueError):
            spec = None
        origin = spec.origin if spec is not None and spec.has_location else None
    if not origin:
        return []
    p = Path(origin)
    if p.name != "__init__.py":
        return [p]
    files = sorted(q for q in p.parent.rglob("*.py") if q.is_file())
    return files[:5000]


def code_digest(modules: list[str]) -> dict[str, str]:
    """sha256 over each named module's source files (``""``: no file found, e.g. builtin)."""
    out: dict[str, str] = {}
    for name in sorted(set(modules)):
        h = hashlib.sha256()
        files = _module_files(name)
        root = files[0].parent if files else None
        for f in files:
            h.update(str(f.relative_to(root) if root else f.name).encode() + b"\0")
            try:
                h.update(f.read_bytes())
            except OSError:
                h.update(b"unreadable")
        out[name] = h.hexdigest() if files else ""
    return out


STATE_FIELDS = ("state", "state_attributes", "pool")
"""Env-file fields that say how states are saved and how many copies hold them, not how
the world moves: left out of the identity the random streams derive from."""


def world_identity(env: Any, start_mode: str, streams: bool = False) -> dict[str, Any]:
    """What makes a world the same world: its definition (without its name, which labels
    it), the sha256 of every Python module it loads (a factory, a plugin, a predicates
    module: editing one invalidates its edges), the simulator libraries' versions, and
    whether states are restored or replayed. ``streams``: the identity edge random streams
    derive from, the same for a world whose states are restored and for the same world
    replayed (:data:`STATE_FIELDS` left out, ``restore``), so both learn the same policies."""
    from importlib.metadata import PackageNotFoundError, version

    from dirl_cli.envs.registry import env_kind
    from dirl_cli.files.dataclass_yaml import to_plain
    from dirl_cli.run.integrity import code_modules

    drop = ("name", "description", *(STATE_FIELDS if streams else ()))
    definition = {k: v for k, v in to_plain(env).items() if k not in drop}
    libs: dict[str, str] = {}
    for dist in env_kind(env).libraries:  # the simulator libraries the kind declares
        try:
            libs[dist] = version(dist)
        except PackageNotFoundError:
            continue
    from dirl_cli.envs.worldfiles import digests

    out = {
        "kind": env.kind,
        "definition": definition,
        "code": code_digest(code_modules(env)),
        "libraries": libs,
        "start_mode": "restore" if streams else start_mode,
    }
    files = digests(env)  # only worlds whose kwargs name files: other keys are unchanged
    if files:
        out["files"] = files
    return out


@dataclass(frozen=True)
class EdgeKey:
    """One edge's key: ``inputs`` (what is hashed), ``key`` (the record's name),
    ``stream`` (what its random streams derive from: the key of its first attempt as if
    the world restored states; a replay-mode edge learns what the restore-mode edge does),
    ``storable`` (False when a start state came from an edge that has no key, in a run
    written before the store)."""

    inputs: dict[str, Any]
    key: str
    stream: str
    storable: bool = True

    def retry(self, attempt: int, episodes: int) -> EdgeKey:
        """The key of a fresh-seed retry: its own record, the first attempt's streams."""
        inputs = {**self.inputs, "attempt": attempt, "episodes": episodes}
        return EdgeKey(inputs, digest(inputs), self.stream, self.storable)


def make_key(
    inputs: dict[str, Any], stream_inputs: dict[str, Any], storable: bool = True
) -> EdgeKey:
    key = digest(inputs)
    stream = key if stream_inputs == inputs else digest(stream_inputs)
    return EdgeKey(inputs, key, stream, storable)


# ------------------------------------------------------------------ records


@dataclass
class StoredEdge:
    """A record read back: what training the edge returned, and its files' contents."""

    key: str
    tensors: dict[str, Any]
    architecture: dict[str, Any]
    states: np.ndarray
    log: list[dict[str, Any]]
    successes: int
    episodes: int
    train_env_steps: int
    estimate_env_steps: int
    wall_s: float
    stop: str
    about: dict[str, Any] = field(default_factory=dict)

    @property
    def env_steps(self) -> int:
        return self.train_env_steps + self.estimate_env_steps


_INT_FIELDS = ("successes", "episodes", "train_env_steps", "estimate_env_steps", "reached_states")


_HEX = frozenset("0123456789abcdef")
_OWN_IN_SHARD = re.compile(r"[0-9a-f]{64}(\.lock)?|\.(tmp|old)-[0-9a-f]{64}-.*")


def _is_regular(path: Path) -> bool:
    """Whether ``path`` is a regular file itself (lstat: not a symlink, FIFO, device, folder)."""
    try:
        return stat.S_ISREG(os.lstat(path).st_mode)
    except OSError:
        return False


def _is_real_dir(path: Path) -> bool:
    try:
        return stat.S_ISDIR(os.lstat(path).st_mode)
    except OSError:
        return False


def _own_entry(p: Path) -> bool:
    """Whether a top-level entry of a store folder is one dirl writes: the marker (or its
    temporary file), or a shard folder holding only records, locks and temporary folders."""
    name = p.name
    if name == MARKER or (name.startswith(f".{MARKER}.") and name.endswith(".tmp")):
        return True
    if len(name) != 2 or not set(name) <= _HEX or not _is_real_dir(p):
        return False
    return all(_OWN_IN_SHARD.fullmatch(q.name) for q in p.iterdir())


MAX_WALL_S = 1e7
"""Longest training a record may say it took (115 days)."""
TRAIN_STEPS_FACTOR = 4
"""A learner's env steps stay within this many times its budget of episodes of full
length (its check rollouts on top: the shipped learners stay under 1.1x)."""


def _check_bounds(rpath: Path, data: dict[str, Any], inputs: dict[str, Any]) -> None:
    """The record's counts within what its inputs allow: the estimate's steps within its
    episodes of full length (a replayed start path counted), the learner's within
    :data:`TRAIN_STEPS_FACTOR` times its budget, one log row per iteration at most per episode."""
    t = inputs.get("train") if isinstance(inputs.get("train"), dict) else {}
    steps, budget = t.get("steps_per_edge"), inputs.get("episodes", t.get("episodes_per_edge"))
    if not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in (steps, budget)):
        raise CheckpointError(f"{rpath}: its inputs have no step or episode budget")
    legs = len(inputs.get("start") or []) + 1
    iters = data.get("iterations")
    if not isinstance(iters, int) or isinstance(iters, bool) or not 0 <= iters <= budget:
        raise CheckpointError(f"{rpath}: `iterations` is not a count up to the budget ({budget:,})")
    if data["estimate_env_steps"] > data["episodes"] * steps * legs:
        raise CheckpointError(f"{rpath}: `estimate_env_steps` exceeds its episodes x steps")
    if data["train_env_steps"] > TRAIN_STEPS_FACTOR * budget * steps * legs:
        raise CheckpointError(
            f"{rpath}: `train_env_steps` exceeds {TRAIN_STEPS_FACTOR}x its budget"
        )


def _check_header(path: Path, name: str, data: dict[str, Any], sim: Any = None) -> None:
    """A record file's size and header fit the record (``policy.safetensors``: the tensors
    of its architecture; ``states.npy``: its reached states, of the world's width where
    ``sim`` is given; ``log.jsonl``: at most :data:`MAX_LOG_BYTES`), read before its data."""
    from dirl_cli.algos.nets import MLPPolicy
    from dirl_cli.files import safeio

    if name == "log.jsonl":
        if safeio.file_size(path) > MAX_LOG_BYTES:
            raise CheckpointError(f"{path}: larger than {MAX_LOG_BYTES >> 20} MiB")
        return
    if name == "policy.safetensors":
        shapes = MLPPolicy.shapes(data.get("architecture"))
        if shapes is None:
            raise CheckpointError(f"{path}: the record's `architecture` is not an MLP's")
        with contextlib.closing(ck._open_data(path, "edge weights")) as f:
            ck._check_shapes(path, ck.tensor_header(f, path), shapes)
        return
    cols = sim.state_dim if sim is not None else None
    with contextlib.closing(ck._open_data(path, "states")) as f:
        _npy_fits(f, path, data["reached_states"], cols)


def _npy_fits(f: Any, path: Path, rows: int, cols: int | None) -> None:
    """The ``.npy`` header of ``f`` says rows x cols (the world's width where known)."""
    shape, _dtype = ck.array_header(f, path)
    if len(shape) != 2 or shape[0] != rows or (cols is not None and shape[1] != cols):
        raise CheckpointError(
            f"{path}: states of shape {shape}, the record says {rows} rows"
            + (f" of {cols} coordinates" if cols is not None else "")
        )


def _note_stderr(text: str) -> None:
    sys.stderr.write(f"{text}\n")


def _warn_stderr(text: str) -> None:
    sys.stderr.write(f"warning: {text}\n")


class Refused(OSError):
    """A store entry that is not what dirl writes there (a symlink, a file for a folder)."""


class EdgeStore:
    """An edge store at ``root`` (created on first write). ``warn`` gets every one-line
    warning (a damaged record, a store that cannot be written)."""

    def __init__(self, root: Path | str, warn: Callable[[str], None] | None = None):
        self.root = Path(root).expanduser()
        self.warn = warn or _warn_stderr
        self.note: Callable[[str], None] = _note_stderr
        """Gets what the store does that a user waits for (another process's lock)."""
        self._warned: set[str] = set()
        self.readonly = False

    def __repr__(self) -> str:
        return f"EdgeStore({str(self.root)!r})"

    def __getstate__(self) -> dict[str, Any]:  # to worker processes: the path alone
        return {"root": str(self.root)}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["root"])

    # -- paths
    def record_dir(self, key: str) -> Path:
        return self.root / key[:2] / key

    def lock_path(self, key: str) -> Path:
        return self.root / key[:2] / f"{key}.lock"

    def has(self, key: str) -> bool:
        """Whether a record of ``key`` is there (not checked: :meth:`get` checks)."""
        return (self.record_dir(key) / "record.json").is_file()

    def _say(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.warn(text)

    # -- reading
    def get(self, key: EdgeKey, sim: Any) -> StoredEdge | None:
        """The record of ``key`` checked in full, or None: absent, or refused (damaged,
        foreign) with one warning (the caller trains the edge and :meth:`put` replaces it)."""
        d = self.record_dir(key.key)
        if os.path.lexists(d.parent) and not _is_real_dir(d.parent):
            self._say("shard:" + str(d.parent), self._refusal(d.parent))
            return None
        if not os.path.lexists(d):
            return None
        if not _is_real_dir(d):  # lstat: a symlink (to itself, elsewhere), a file, a FIFO
            what = "a symlink" if os.path.islink(d) else "not a folder"
            self._say(key.key, f"edge store: {d}: {what}, not a record folder; {_FIX}")
            return None
        try:
            rec = self._read(d, key, sim)
        except CheckpointError as e:
            self._say(key.key, f"edge store: {e}; {_FIX}")
            return None
        except OSError as e:
            self._say(key.key, f"edge store: {d}: unreadable ({e.strerror or e}); {_FIX}")
            return None
        with contextlib.suppress(OSError):  # last use, for `dirl store gc --older-than`
            os.utime(d / "record.json")
        return rec

    def refuse(self, key: str, why: str) -> None:
        """A record read back that fails a check only its caller can make: one warning (the
        caller trains the edge, and :meth:`put` replaces the record)."""
        self._say(key, f"edge store: {why}; {_FIX}")

    def _inside(self, path: Path) -> None:
        try:
            root, real = self.root.resolve(), path.resolve()
        except (OSError, RuntimeError):  # a symlink loop
            raise CheckpointError(f"{path}: a symlink loop; a store record holds only its own files") from None
        if path.is_symlink() or root not in real.parents:
            raise CheckpointError(
                f"{path}: a symlink (to {real}); a store record holds only its own files"
            )

    def _record(
        self, d: Path, key: EdgeKey, sim: Any = None
    ) -> tuple[dict[str, Any], dict[str, Path]]:
        """``record.json`` of ``d`` checked (format, its key, its inputs, counts, types) and
        the paths of its files, each a plain file inside the store with its recorded hash."""
        from dirl_cli.files.jsonio import read_json

        self._inside(d)
        rpath = d / "record.json"
        if not os.path.lexists(rpath):
            raise CheckpointError(f"{d}: no record.json (an incomplete or damaged record)")
        self._inside(rpath)
        if not _is_regular(rpath):
            raise CheckpointError(f"{rpath}: not a regular file")
        data = read_json(rpath, "edge record", MAX_RECORD_BYTES)
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            got = data.get("format") if isinstance(data, dict) else None
            raise CheckpointError(f"{rpath}: not an edge record of format {FORMAT} ({got!r})")
        inputs = data.get("inputs")
        if data.get("key") != d.name or not isinstance(inputs, dict) or digest(inputs) != d.name:
            raise CheckpointError(
                f"{rpath}: a foreign record (its key or inputs do not hash to its name {d.name[:12]})"
            )
        if inputs != key.inputs:
            raise CheckpointError(f"{rpath}: its inputs are not this edge's")
        for k in _INT_FIELDS:
            v = data.get(k)
            if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                raise CheckpointError(f"{rpath}: `{k}` is missing or not a count")
        if not 0 <= data["successes"] <= data["episodes"]:
            raise CheckpointError(f"{rpath}: more successes than episodes")
        if data["episodes"] != inputs.get("train", {}).get("estimate_episodes"):
            raise CheckpointError(f"{rpath}: `episodes` is not the estimate's")
        if data["reached_states"] != data["successes"]:
            raise CheckpointError(
                f"{rpath}: {data['reached_states']} reached states for "
                f"{data['successes']} successes (one per success)"
            )
        _check_bounds(rpath, data, inputs)
        wall, stop, arch = data.get("wall_s"), data.get("stop"), data.get("architecture")
        if (not isinstance(wall, int | float) or isinstance(wall, bool)
                or not 0 <= wall <= MAX_WALL_S):  # fmt: skip
            raise CheckpointError(f"{rpath}: `wall_s` is not a number of seconds in [0, 1e7]")
        if not isinstance(stop, str) or not isinstance(arch, dict):
            raise CheckpointError(f"{rpath}: `stop` or `architecture` has the wrong type")
        if len(stop) > 200 or not stop.isprintable():
            raise CheckpointError(
                f"{rpath}: `stop` is not one printable line of at most 200 characters"
            )
        return data, self._files(d, rpath, data.get("files"), data, sim)

    def _files(
        self, d: Path, rpath: Path, hashes: Any, data: dict[str, Any], sim: Any = None
    ) -> dict[str, Path]:
        """The record's files, each a regular file inside the store whose header fits the
        record (checked first: no data byte of a file that cannot fit is read or hashed)
        with its recorded hash."""
        if not isinstance(hashes, dict) or sorted(hashes) != sorted(FILES):
            raise CheckpointError(f"{rpath}: `files` must list {', '.join(FILES)}")
        paths = {}
        for name in FILES:
            p = d / name
            if not _is_regular(p):
                raise CheckpointError(f"{p}: missing, or not a regular file")
            self._inside(p)
            _check_header(p, name, data, sim)
            if ck.sha256(p) != hashes[name]:
                raise CheckpointError(
                    f"{p}: checksum does not match its record (the file was changed or truncated)"
                )
            paths[name] = p
        return paths

    def _read(self, d: Path, key: EdgeKey, sim: Any) -> StoredEdge:
        from dirl_cli.algos.nets import MLPPolicy
        from dirl_cli.run.integrity import check_policy, check_states
        from dirl_cli.run.tensorcheck import check_tensors

        data, paths = self._record(d, key, sim)
        arch, wall, stop = data["architecture"], data["wall_s"], data["stop"]
        wpath = paths["policy.safetensors"]
        tensors = check_tensors(wpath, ck.load_tensors(wpath, shapes=MLPPolicy.shapes(arch)))
        try:
            policy = MLPPolicy.from_state(tensors, arch)
        except (KeyError, ValueError, TypeError, IndexError) as e:
            raise CheckpointError(
                f"{wpath}: weights do not fit the recorded architecture ({e})"
            ) from None
        check_policy(wpath, policy)
        if sim is not None and (policy.obs_dim, policy.act_dim) != (sim.obs_dim, sim.act_dim):
            raise CheckpointError(f"{wpath}: the policy does not fit this world's dimensions")
        spath = paths["states.npy"]
        fake = SimpleNamespace(
            key=d.name[:12], reached_states=data["reached_states"], successes=data["successes"]
        )
        cols = sim.state_dim if sim is not None else None
        states = check_states(spath, ck.load_array(spath, None, data["reached_states"], cols), fake, sim)  # type: ignore[arg-type]
        if len(states) != data["reached_states"]:
            raise CheckpointError(
                f"{spath}: {len(states)} rows, the record says {data['reached_states']}"
            )
        log = _read_log(paths["log.jsonl"])
        if len(log) != data["iterations"]:
            raise CheckpointError(
                f"{paths['log.jsonl']}: {len(log)} rows, the record says {data['iterations']}"
            )
        about = data.get("about") if isinstance(data.get("about"), dict) else {}
        return StoredEdge(
            key=d.name,
            tensors=tensors,
            architecture=arch,
            states=states,
            log=log,
            successes=data["successes"],
            episodes=data["episodes"],
            train_env_steps=data["train_env_steps"],
            estimate_env_steps=data["estimate_env_steps"],
            wall_s=float(wall),
            stop=stop,
            about=about,
        )

    # -- writing
    def put(
        self,
        key: EdgeKey,
        tensors: dict[str, Any],
        architecture: dict[str, Any],
        states: np.ndarray,
        log: list[dict[str, Any]],
        stats: dict[str, Any],
        about: dict[str, Any],
    ) -> bool:
        """Write the record of ``key`` (replacing a damaged one); False, after a warning,
        when the store cannot be written (the run goes on without it)."""
        if self.readonly:
            return False
        try:
            self._put(key, tensors, architecture, states, log, stats, about)
            return True
        except Refused as e:
            self._say("shard:" + str(self.record_dir(key.key).parent), str(e))
            return False
        except (OSError, ValueError) as e:
            what = getattr(e, "strerror", None) or e
            self._say(
                "put:" + key.key,
                f"edge store: cannot write {self.record_dir(key.key)} ({what}); the run goes on without it",
            )
            return False

    def _put(self, key, tensors, architecture, states, log, stats, about) -> None:
        shard = self._shard(key.key)
        tmp = Path(tempfile.mkdtemp(prefix=f".tmp-{key.key}-", dir=shard))
        try:
            files = {
                "policy.safetensors": ck.save_tensors(tmp / "policy.safetensors", tensors),
                "states.npy": ck.save_array(tmp / "states.npy", states),
            }
            ck.atomic_write_text(tmp / "log.jsonl", "".join(json.dumps(r) + "\n" for r in log))
            files["log.jsonl"] = ck.sha256(tmp / "log.jsonl")
            record = {
                "format": FORMAT,
                "key": key.key,
                **stats,
                "reached_states": len(states),
                "architecture": architecture,
                "files": files,
                "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "about": about,
                "inputs": key.inputs,
            }
            ck.write_json(tmp / "record.json", record)
            os.chmod(tmp, 0o777 & ~ck._umask())
            final = self.record_dir(key.key)
            if final.exists() or final.is_symlink():  # refused on read: set it aside first
                old = shard / f".old-{key.key}-{os.getpid()}-{time.monotonic_ns()}"
                os.rename(final, old)
                _remove(old)
            os.rename(tmp, final)
        except BaseException:
            _remove(tmp)
            raise

    def _mark(self) -> None:
        """Write the marker (atomically) unless it is there: before any lock or record, so a
        folder dirl created is never left without one."""
        marker = self.root / MARKER
        if _is_regular(marker):
            return
        if os.path.lexists(marker):
            raise OSError(f"{marker} is not a regular file")
        self.root.mkdir(parents=True, exist_ok=True)
        ck.write_json(marker, {"format": FORMAT, "what": "dirl edge store"})

    def open_for_writing(self) -> bool:
        """Create the store's folder and marker now (before any training); False when the
        store is there but cannot be written (it is read, not written: one warning); an
        OSError when it cannot be created at all."""
        self.root.mkdir(parents=True, exist_ok=True)
        if _is_regular(self.root / MARKER) and not os.access(self.root, os.W_OK | os.X_OK):
            self.readonly = True
            self.warn(
                f"edge store: {self.root} is read-only: its records are read, none is written"
            )
            return False
        self._mark()
        return True

    def _shard(self, key: str) -> Path:
        """The key's shard folder, a real folder inside the store (created; marker first);
        OSError naming it when it is a symlink or not a folder (nothing is written through it)."""
        self._mark()
        shard = self.root / key[:2]
        if os.path.lexists(shard) and not _is_real_dir(shard):
            raise Refused(self._refusal(shard))
        shard.mkdir(exist_ok=True)
        return shard

    def _refusal(self, shard: Path) -> str:
        what = "a symlink" if shard.is_symlink() else "not a folder"
        return (
            f"edge store: {shard} is {what}; nothing is read or written through it: its "
            "edges are trained without the store (remove it)"
        )

    # -- the lock of a key
    @contextlib.contextmanager
    def lock(
        self, key: str, waiting: Callable[[int | None], None] | None = None
    ) -> Iterator[None]:
        """Hold ``key``'s lock: one process trains an edge; the others wait, then read it.
        A store that cannot hold a lock file (read-only) is used without one, after a warning."""
        path = self.lock_path(key)
        if self.readonly:
            yield
            return
        try:
            shard = self._shard(key)
            odd = _odd_lock(path)
            if odd:  # a symlink, folder, FIFO, or a hard link to a file elsewhere
                self._say("lockfix:" + key, f"edge store: {path}: {odd}; replaced")
                old = shard / f".old-{key}-{os.getpid()}-{time.monotonic_ns()}"
                os.rename(path, old)
                _remove(old)
            if fcntl is not None:
                release = _flock(path, waiting)
            else:
                release = _file_lock(path, waiting=waiting)
        except Refused as e:
            self._say("shard:" + str(path.parent), str(e))
            yield
            return
        except OSError as e:
            self._say(
                "lock:" + key,
                f"edge store: cannot lock {path} ({e.strerror or e}); going on without the lock",
            )
            yield
            return
        try:
            yield
        finally:
            release()

    # -- listing, size, cleaning
    def check_root(self) -> None:
        """A folder that exists must be an edge store of this format (its marker), or hold
        only what dirl writes into a store (a store whose first writer stopped before its
        marker: adopted), or be empty."""
        from dirl_cli.files.jsonio import read_json

        if not self.root.exists():
            return
        if not self.root.is_dir():
            raise DirlError(f"{self.root}: not a folder; --store takes an edge store folder")
        marker = self.root / MARKER
        if os.path.lexists(marker):
            if not _is_regular(marker):
                raise DirlError(f"{marker}: not a regular file; remove it, or give another folder")
            try:
                data = read_json(marker, "edge store marker")
            except (CheckpointError, OSError) as e:
                raise DirlError(
                    f"{marker}: damaged ({str(e).split(': ', 1)[-1][:80]}); remove it "
                    "(the records are checked one by one), or give another folder"
                ) from None
            got = data.get("format") if isinstance(data, dict) else None
            if got != FORMAT:
                raise DirlError(
                    f"{self.root}: an edge store of format {got!r}, not {FORMAT} (written by "
                    "another dirl); use that dirl, or give another folder"
                )
            return
        if not all(_own_entry(p) for p in self.root.iterdir()):
            raise DirlError(
                f"{self.root}: not an edge store (no {MARKER}); give the folder `dirl train "
                "--store` wrote, or an empty one"
            )

    def _shard_entries(self) -> Iterator[Path]:
        """Every entry of every two-character shard folder, in order."""
        if not self.root.is_dir():
            return
        for shard in sorted(self.root.iterdir()):
            if len(shard.name) == 2 and not shard.is_symlink() and shard.is_dir():
                yield from sorted(shard.iterdir())

    def records(self) -> Iterator[Path]:
        for d in self._shard_entries():
            if len(d.name) == 64 and not d.name.startswith(".") and (
                _is_real_dir(d) or d.is_symlink()  # a linked record: listed as damaged
            ):
                yield d

    def leftovers(self) -> Iterator[Path]:
        """Temporary and set-aside folders of writers, and lock files."""
        for p in self._shard_entries():
            if p.name.startswith((".tmp-", ".old-")) or p.name.endswith(".lock"):
                yield p


def _read_log(path: Path) -> list[dict[str, Any]]:
    from dirl_cli.files import safeio

    if safeio.file_size(path) > MAX_LOG_BYTES:
        raise CheckpointError(f"{path}: larger than {MAX_LOG_BYTES >> 20} MiB")
    try:
        text = safeio.read_bytes(path, MAX_LOG_BYTES).decode("utf-8")
    except UnicodeDecodeError:
        raise CheckpointError(f"{path}: not UTF-8 text") from None
    rows = []
    for n, line in enumerate(text.splitlines(), 1):
        try:
            row = json.loads(line) if len(line) < 1 << 20 else None
        except (ValueError, RecursionError):
            row = None
        if not isinstance(row, dict):
            raise CheckpointError(f"{path}:{n}: not a log row (one JSON object a line)")
        rows.append(row)
    return rows


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(OSError):
            path.unlink()


def _odd_lock(path: Path) -> str:
    """Why the lock entry ``path`` is not a lock file dirl may write ("" when it is, or is
    absent): not a regular file, or a file with another name (a hard link), which is
    removed (its other name's file is left as it is) rather than written."""
    try:
        st = os.lstat(path)
    except OSError:
        return ""
    if not stat.S_ISREG(st.st_mode):
        return "not a regular file"
    if st.st_nlink != 1:
        return f"a hard link ({st.st_nlink} names for one file), never written"
    return ""


def _holder(fd: int) -> int | None:
    """The pid a lock file's holder wrote into it (None: unreadable)."""
    try:
        text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
        return int(text) if text.isdigit() else None
    except OSError:
        return None


def _flock(path: Path, waiting: Callable[[int | None], None] | None = None) -> Callable[[], None]:
    """An exclusive flock on ``path`` (waits for the holder); the file may have been removed
    by `dirl store gc` between open and lock, so the lock counts only on the file still there."""
    from dirl_cli.files import safeio

    while True:
        fd = safeio.open_lock(path, 0o666 & ~ck._umask())
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                if waiting is not None:
                    waiting(_holder(fd))
                    waiting = None
                fcntl.flock(fd, fcntl.LOCK_EX)
            try:
                same = os.stat(path, follow_symlinks=False).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
        except BaseException:
            os.close(fd)
            raise
        if same:
            try:
                safeio.write_pid(fd, path)
            except BaseException:
                os.close(fd)
                raise
            return lambda: os.close(fd)
        os.close(fd)


def _file_lock(
    path: Path,
    stale_s: float = STALE_S,
    poll_s: float = 0.2,
    waiting: Callable[[int | None], None] | None = None,
) -> Callable[[], None]:
    """Where there is no fcntl: ``O_CREAT | O_EXCL`` on ``path``; the holder touches it every
    ``stale_s / 10``, and a file nobody touched for ``stale_s`` (a crashed holder) is taken over."""
    while True:
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666 & ~ck._umask())
            break
        except FileExistsError:
            try:
                age = time.time() - path.stat().st_mtime
            except FileNotFoundError:
                continue
            if age > stale_s:
                with contextlib.suppress(FileNotFoundError):
                    path.unlink()
                continue
            if waiting is not None:
                waiting(None)
                waiting = None
            time.sleep(poll_s)
    os.write(fd, f"{os.getpid()}\n".encode())
    os.close(fd)
    stop = threading.Event()

    def beat() -> None:
        while not stop.wait(stale_s / 10):
            with contextlib.suppress(OSError):
                os.utime(path)

    t = threading.Thread(target=beat, daemon=True)
    t.start()

    def release() -> None:
        stop.set()
        t.join()
        with contextlib.suppress(OSError):
            path.unlink()

    return release


@contextlib.contextmanager
def _try_flock(path: Path) -> Iterator[bool | None]:
    """The lock file ``path`` taken without waiting and without following a link: True while
    held here, False when another process holds it, None when it cannot be opened."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError:
        yield None
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            yield False
            return
        except OSError:
            yield None
            return
        yield True
    finally:
        os.close(fd)  # releases the lock


def lock_is_held(path: Path) -> bool:
    """Whether a live process holds the lock file ``path``."""
    if fcntl is None:
        try:
            return time.time() - path.stat().st_mtime <= STALE_S
        except FileNotFoundError:
            return False
    with _try_flock(path) as got:
        return got is False


def remove_stale_lock(path: Path) -> bool:
    """Remove the lock file ``path`` unless a live process holds it (taken while removing,
    so no writer gets it in between); True when removed."""
    if fcntl is None:
        if lock_is_held(path):
            return False
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
        return True
    with _try_flock(path) as got:
        if not got:
            return False
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
        return True


def dir_size(path: Path) -> int:
    """Bytes of the regular files under ``path``; no symlink is followed."""
    if not _is_real_dir(path):
        return os.lstat(path).st_size if _is_regular(path) else 0
    total = 0
    for top, _dirs, files in os.walk(path):  # followlinks=False
        for name in files:
            with contextlib.suppress(OSError):
                st = os.lstat(os.path.join(top, name))
                if stat.S_ISREG(st.st_mode):
                    total += st.st_size
    return total


# ------------------------------------------------------------------ ls, du, gc


@dataclass
class Listed:
    """One record as ``dirl store ls`` shows it (read without checking its tensors)."""

    path: Path
    size: int
    age_s: float
    data: dict[str, Any] | None
    problem: str = ""


def _quick_check(d: Path) -> tuple[dict[str, Any] | None, str]:
    """A record's JSON and the hashes of its files (no simulator: the tensors' content is
    checked when a run reads the record); (data, "") or (None, why it is damaged)."""
    from dirl_cli.files.jsonio import read_json

    try:
        if d.is_symlink():
            return None, "a symlink"
        if not _is_regular(d / "record.json"):
            return None, "record.json is missing or not a regular file"
        data = read_json(d / "record.json", "edge record", MAX_RECORD_BYTES)
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            return None, "not an edge record"
        inputs = data.get("inputs")
        if data.get("key") != d.name or not isinstance(inputs, dict) or digest(inputs) != d.name:
            return None, "foreign (its inputs do not hash to its name)"
        for k in _INT_FIELDS:
            v = data.get(k)
            if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                return None, f"`{k}` is missing or not a count"
        hashes = data.get("files")
        if not isinstance(hashes, dict) or sorted(hashes) != sorted(FILES):
            return None, "no file list"
        for name in FILES:
            p = d / name
            if not _is_regular(p):
                return None, f"{name} is missing or changed"
            _check_header(p, name, data)  # its size and header before its bytes are hashed
            if ck.sha256(p) != hashes[name]:
                return None, f"{name} is missing or changed"
        return data, ""
    except (CheckpointError, OSError, ValueError, TypeError) as e:
        return None, str(e).split(": ", 1)[-1][:80]


def list_records(store: EdgeStore, check: bool = True) -> list[Listed]:
    now = time.time()
    out = []
    for d in store.records():
        try:
            age = now - (d / "record.json").stat().st_mtime
        except OSError:
            age = now - d.lstat().st_mtime
        data, problem = _quick_check(d) if check else (None, "")
        out.append(Listed(d, dir_size(d), max(0.0, age), data, problem))
    return out


@dataclass
class Cleaned:
    """What ``dirl store gc`` removed (or would remove, with ``dry_run``)."""

    records: list[Path] = field(default_factory=list)
    damaged: list[Path] = field(default_factory=list)
    temporary: list[Path] = field(default_factory=list)
    locks: list[Path] = field(default_factory=list)
    bytes: int = 0
    kept: list[tuple[Path, str]] = field(default_factory=list)
    """What could not be removed (a read-only or immutable store), and why."""


def collect(store: EdgeStore, older_than_s: float | None, dry_run: bool = False) -> Cleaned:
    """Remove records unused for ``older_than_s`` (None: none by age), damaged records,
    temporary folders of writers that died (older than :data:`TEMP_GRACE_S`, their key's
    lock free) and lock files nobody holds."""
    out = Cleaned()
    now = time.time()
    for item in list_records(store):
        if item.problem:
            if not lock_is_held(store.lock_path(item.path.name)):
                out.damaged.append(item.path)
                out.bytes += item.size
        elif older_than_s is not None and item.age_s > older_than_s:
            out.records.append(item.path)
            out.bytes += item.size
    for p in store.leftovers():
        if p.name.endswith(".lock"):
            continue
        key = p.name.split("-")[1] if p.name.count("-") >= 2 else ""
        try:
            age = now - p.lstat().st_mtime
        except OSError:
            continue
        if age > TEMP_GRACE_S and not (key and lock_is_held(store.lock_path(key))):
            out.temporary.append(p)
            out.bytes += dir_size(p)
    if dry_run:
        out.locks = [
            p
            for p in store.leftovers()
            if p.name.endswith(".lock") and (not _is_regular(p) or not lock_is_held(p))
        ]
        return out
    for p in out.records + out.damaged:
        key = p.name
        with store.lock(key):  # no reader or writer of the key in between
            _remove(p)
    for p in out.temporary:
        _remove(p)
    out.locks = _remove_free_locks(store)
    for group in (out.records, out.damaged, out.temporary, out.locks):
        for p in list(group):
            if os.path.lexists(p):  # rmtree and unlink failed quietly: say so, not "removed"
                group.remove(p)
                out.kept.append((p, _why_kept(p)))
                out.bytes -= dir_size(p) if group is not out.locks else 0
    return out


def _why_kept(path: Path) -> str:
    """Why ``path`` could not be removed, in words (its folder's write permission)."""
    parent = path.parent if not _is_real_dir(path) else path
    if not os.access(path.parent, os.W_OK) or not os.access(parent, os.W_OK):
        return "permission denied: the store is read-only"
    return "it could not be removed (an immutable file or a busy folder)"


def _remove_free_locks(store: EdgeStore) -> list[Path]:
    """Remove the lock files nobody holds, and lock entries that are no regular file (a
    symlink is removed, never followed); one warning for an entry that cannot go."""
    gone = []
    for p in list(store.leftovers()):
        if not p.name.endswith(".lock"):
            continue
        try:
            if not _is_regular(p):
                _remove(p)
                gone.append(p)
            elif remove_stale_lock(p):
                gone.append(p)
        except OSError as e:
            store.warn(f"edge store: cannot remove {p} ({e.strerror or e})")
    return gone


def parse_age(text: str) -> float:
    """``30d``, ``12h``, ``90m``, ``45s``, ``2w`` -> seconds (ValueError otherwise)."""
    import re

    m = re.fullmatch(r"\s*(\d+(?:\.\d+)?)\s*([smhdw])\s*", text or "")
    if not m:
        raise ValueError(text)
    unit = {"s": 1, "m": 60, "h": 3600, "d": 86400, "w": 7 * 86400}[m.group(2)]
    return float(m.group(1)) * unit
