"""The lock of a key: an exclusive ``fcntl.flock`` on its lock file (where there is no
fcntl, an ``O_EXCL`` file with a heartbeat), whether a live process holds one, removal of
a lock nobody holds, and the lock entries that are no lock file dirl may write."""

from __future__ import annotations

import contextlib
import os
import stat
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from dirl_cli.run import checkpoint as ck

try:  # POSIX; elsewhere locks are O_EXCL files with a heartbeat
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

STALE_S = 600.0
"""A lock file without fcntl whose holder has not touched it for this long is stale."""


def odd_lock(path: Path) -> str:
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


def acquire(path: Path, waiting: Callable[[int | None], None] | None = None) -> Callable[[], None]:
    """Take the lock file ``path`` (waiting for its holder; ``waiting`` is told the holder's
    pid first, None where unknown) and return what releases it: a flock, or where there is
    no fcntl an ``O_EXCL`` file."""
    if fcntl is not None:
        return _flock(path, waiting)
    return _file_lock(path, waiting=waiting)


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
