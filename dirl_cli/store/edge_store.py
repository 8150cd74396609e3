"""The edge store: DiRL edge policies kept across runs, addressed by what determines them.

An edge's training depends only on its world, its target and safety predicates, the
states it starts from (the edges on the path that reached them), its learner and train
settings and the seed. :func:`dirl_cli.methods.edges.edge_key` writes those down as one JSON object;
its SHA-256 is the edge's **key**, and the edge's random streams derive from the key
(:func:`~dirl_cli.store.keys.key_words`), so the same edge in two specs is trained the same way, and a record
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
import json
import os
import re
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from dirl_cli.core.errors import CheckpointError, DirlError
from dirl_cli.run import checkpoint as ck
from dirl_cli.store.keys import EdgeKey, digest
from dirl_cli.store.locks import acquire, odd_lock
from dirl_cli.store.records import (
    FILES,
    FORMAT,
    INT_FIELDS,
    MAX_RECORD_BYTES,
    MAX_WALL_S,
    StoredEdge,
    check_bounds,
    check_header,
    is_real_dir,
    is_regular,
    policy_class,
    read_log,
    remove_path,
)

MARKER = "dirl-edge-store.json"
ENV_VAR = "DIRL_STORE"
"""Where the default store is (a path), or ``off`` for none."""
OFF = ("", "off", "none", "no", "0", "false")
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


_HEX = frozenset("0123456789abcdef")
_OWN_IN_SHARD = re.compile(r"[0-9a-f]{64}(\.lock)?|\.(tmp|old)-[0-9a-f]{64}-.*")


def _own_entry(p: Path) -> bool:
    """Whether a top-level entry of a store folder is one dirl writes: the marker (or its
    temporary file), or a shard folder holding only records, locks and temporary folders."""
    name = p.name
    if name == MARKER or (name.startswith(f".{MARKER}.") and name.endswith(".tmp")):
        return True
    if len(name) != 2 or not set(name) <= _HEX or not is_real_dir(p):
        return False
    return all(_OWN_IN_SHARD.fullmatch(q.name) for q in p.iterdir())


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
        if os.path.lexists(d.parent) and not is_real_dir(d.parent):
            self._say("shard:" + str(d.parent), self._refusal(d.parent))
            return None
        if not os.path.lexists(d):
            return None
        if not is_real_dir(d):  # lstat: a symlink (to itself, elsewhere), a file, a FIFO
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
            raise CheckpointError(
                f"{path}: a symlink loop; a store record holds only its own files"
            ) from None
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
        if not is_regular(rpath):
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
        for k in INT_FIELDS:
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
        check_bounds(rpath, data, inputs)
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
            if not is_regular(p):
                raise CheckpointError(f"{p}: missing, or not a regular file")
            self._inside(p)
            check_header(p, name, data, sim)
            if ck.sha256(p) != hashes[name]:
                raise CheckpointError(
                    f"{p}: checksum does not match its record (the file was changed or truncated)"
                )
            paths[name] = p
        return paths

    def _read(self, d: Path, key: EdgeKey, sim: Any) -> StoredEdge:
        from dirl_cli.run.integrity import check_policy, check_states
        from dirl_cli.run.tensorcheck import check_tensors

        data, paths = self._record(d, key, sim)
        arch, wall, stop = data["architecture"], data["wall_s"], data["stop"]
        wpath = paths["policy.safetensors"]
        cls = policy_class(wpath, data["inputs"])
        tensors = check_tensors(wpath, ck.load_tensors(wpath, shapes=cls.shapes(arch)))
        try:
            policy = cls.from_state(tensors, arch)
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
        states = check_states(
            spath, ck.load_array(spath, None, data["reached_states"], cols), fake, sim
        )  # type: ignore[arg-type]
        if len(states) != data["reached_states"]:
            raise CheckpointError(
                f"{spath}: {len(states)} rows, the record says {data['reached_states']}"
            )
        log = read_log(paths["log.jsonl"])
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
                remove_path(old)
            os.rename(tmp, final)
        except BaseException:
            remove_path(tmp)
            raise

    def _mark(self) -> None:
        """Write the marker (atomically) unless it is there: before any lock or record, so a
        folder dirl created is never left without one."""
        marker = self.root / MARKER
        if is_regular(marker):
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
        if is_regular(self.root / MARKER) and not os.access(self.root, os.W_OK | os.X_OK):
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
        if os.path.lexists(shard) and not is_real_dir(shard):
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
    def lock(self, key: str, waiting: Callable[[int | None], None] | None = None) -> Iterator[None]:
        """Hold ``key``'s lock: one process trains an edge; the others wait, then read it.
        A store that cannot hold a lock file (read-only) is used without one, after a warning."""
        path = self.lock_path(key)
        if self.readonly:
            yield
            return
        try:
            shard = self._shard(key)
            odd = odd_lock(path)
            if odd:  # a symlink, folder, FIFO, or a hard link to a file elsewhere
                self._say("lockfix:" + key, f"edge store: {path}: {odd}; replaced")
                old = shard / f".old-{key}-{os.getpid()}-{time.monotonic_ns()}"
                os.rename(path, old)
                remove_path(old)
            release = acquire(path, waiting)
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
            if not is_regular(marker):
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
            if (
                len(d.name) == 64
                and not d.name.startswith(".")
                and (
                    is_real_dir(d) or d.is_symlink()  # a linked record: listed as damaged
                )
            ):
                yield d

    def leftovers(self) -> Iterator[Path]:
        """Temporary and set-aside folders of writers, and lock files."""
        for p in self._shard_entries():
            if p.name.startswith((".tmp-", ".old-")) or p.name.endswith(".lock"):
                yield p
