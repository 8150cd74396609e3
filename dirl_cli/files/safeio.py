"""Opening files of a run or an edge store, which anyone may have written (docs/security.md).

Every file dirl reads from a run or a store is opened here: without blocking (a FIFO or a
device never hangs the open), then checked on the open descriptor to be a regular file of
bounded size before one byte is read. Lock files are opened without following a symlink
and refused when another name links to the same file (its link count is not 1): a lock is
written (the holder's pid), and a hard link would make dirl overwrite a file outside.
"""

from __future__ import annotations

import contextlib
import errno
import os
import stat
from collections.abc import Iterator
from pathlib import Path


class NotRegular(OSError):
    """A file that is not a regular file (a FIFO, a device, a folder, a socket)."""


class Linked(OSError):
    """A lock file with more than one name (a hard link to a file elsewhere)."""


def _kind(mode: int) -> str:
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def open_regular(path: Path | str, limit: int | None = None) -> int:
    """A read-only descriptor of the regular file ``path`` (a symlink to one is followed;
    callers check where links lead). :class:`NotRegular` for anything else, opened without
    blocking so a FIFO never hangs; ``limit``: larger files are an OSError (EFBIG) before
    anything is read."""
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise NotRegular(errno.EINVAL, f"{_kind(st.st_mode)}, not a regular file", str(path))
        if limit is not None and st.st_size > limit:
            raise OSError(
                errno.EFBIG, f"larger than {_size(limit)} ({_size(st.st_size)})", str(path)
            )
        os.set_blocking(fd, True)
    except BaseException:
        os.close(fd)
        raise
    return fd


def _size(n: int) -> str:
    for unit, div in (("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= div:
            return f"{n / div:.3g} {unit}"
    return f"{n} bytes"


@contextlib.contextmanager
def opened(path: Path | str, limit: int | None = None) -> Iterator:
    """``open_regular`` as a binary file object."""
    f = os.fdopen(open_regular(path, limit), "rb")
    try:
        yield f
    finally:
        f.close()


def read_bytes(path: Path | str, limit: int | None = None) -> bytes:
    """The bytes of the regular file ``path`` of at most ``limit`` bytes."""
    with opened(path, limit) as f:
        data = f.read() if limit is None else f.read(limit + 1)
    if limit is not None and len(data) > limit:  # grew since the check
        raise OSError(errno.EFBIG, f"larger than {_size(limit)}", str(path))
    return data


def file_size(path: Path | str) -> int:
    """Bytes of the regular file ``path`` (:class:`NotRegular` otherwise), nothing read."""
    fd = open_regular(path)
    try:
        return os.fstat(fd).st_size
    finally:
        os.close(fd)


def open_lock(path: Path | str, mode: int = 0o666) -> int:
    """A read-write descriptor of the lock file ``path``, created if absent: never through a
    symlink (ELOOP), never blocking, and only a regular file with one name (:class:`Linked`
    for a hard link: writing the pid into it would change the other name's file too).
    Nothing is truncated or written here."""
    fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC, mode)
    try:
        check_lock_fd(fd, path)
        os.set_blocking(fd, True)
    except BaseException:
        os.close(fd)
        raise
    return fd


def check_lock_fd(fd: int, path: Path | str) -> None:
    """The open lock ``fd`` is a regular file with one name (checked again before writing)."""
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        raise NotRegular(errno.EINVAL, f"{_kind(st.st_mode)}, not a regular file", str(path))
    if st.st_nlink != 1:
        raise Linked(
            errno.EMLINK,
            f"a hard link ({st.st_nlink} names for one file), not a lock file of its own",
            str(path),
        )


def write_pid(fd: int, path: Path | str) -> None:
    """Replace the lock file's content with this process's pid, after checking again that
    it has one name (a link made since it was opened is refused, nothing written)."""
    check_lock_fd(fd, path)
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)


def is_link_or_special(path: Path | str) -> str | None:
    """What ``path`` is when it is a symlink or not a regular file (lstat), else None."""
    try:
        st = os.lstat(path)
    except OSError:
        return None
    if stat.S_ISLNK(st.st_mode):
        return "a symlink"
    if not stat.S_ISREG(st.st_mode):
        return _kind(st.st_mode)
    return None
