"""The data dir of one server: its exclusive lock, and the faults of its file system.

One server per data dir: :func:`lock_data_dir` takes an exclusive
``fcntl.flock`` on ``DATA/server.lock`` (held for the life of the process; the
kernel releases it when the process ends, however it ends) and writes the
holder's PID in it. A second server on the same data dir gets
:class:`DataDirBusy` naming that PID, before it opens the job store.

:func:`describe_fault` turns the errors of a full, read-only or forbidden file
system (``OSError`` ENOSPC/EDQUOT/EROFS/EACCES/EPERM, and SQLite's own
``database or disk is full`` / ``attempt to write a readonly database``) into
one line naming the path: ``disk full: DATA/jobs/<id>/runs.csv``.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import sqlite3
from dataclasses import dataclass
from pathlib import Path

LOCK_FILE = "server.lock"

#: errno -> the words a fault line starts with
FAULT_KINDS = {
    errno.ENOSPC: "disk full",
    errno.EDQUOT: "disk full (quota)",
    errno.EROFS: "read-only file system",
    errno.EACCES: "permission denied",
    errno.EPERM: "permission denied",
}


class DataDirBusy(Exception):
    """Another live process holds the data dir's lock."""

    def __init__(self, data_dir: Path, pid: int | None, lock_path: Path) -> None:
        holder = f"PID {pid}" if pid is not None else "a process whose PID is not recorded"
        super().__init__(
            f"data dir {data_dir} is in use by another server ({holder}; lock file "
            f"{lock_path}); stop it or give this server another --data"
        )
        self.pid = pid


class DataDirUnusable(Exception):
    """The data dir cannot be written (read-only file system, permissions, full)."""


@dataclass
class DataDirLock:
    """The held lock of one data dir (released by :meth:`release` or the process's end)."""

    data_dir: Path
    path: Path
    fd: int | None

    def release(self) -> None:
        if self.fd is not None:
            with contextlib.suppress(OSError):
                fcntl.flock(self.fd, fcntl.LOCK_UN)
            with contextlib.suppress(OSError):
                os.close(self.fd)
            self.fd = None

    @property
    def held(self) -> bool:
        return self.fd is not None


def describe_fault(exc: BaseException, path: Path | str | None = None) -> str | None:
    """``"<kind>: <path>"`` for a file-system fault, else ``None``.

    ``path`` names the file when the error does not (SQLite's errors never do:
    give the database's path).
    """
    if isinstance(exc, sqlite3.OperationalError | sqlite3.DatabaseError):
        text = str(exc).lower()
        store = path if path is not None else "the job store"
        if "full" in text:
            return f"disk full: {store}"
        if "readonly" in text or "read-only" in text:
            return f"read-only: {store} cannot be written"
        if "unable to open" in text or "disk i/o" in text:
            return f"the job store cannot be opened or written: {store} ({exc})"
        return None
    if isinstance(exc, OSError) and exc.errno in FAULT_KINDS:
        where = exc.filename if exc.filename is not None else path
        return f"{FAULT_KINDS[exc.errno]}: {where if where is not None else '?'}"
    return None


def _read_pid(path: Path) -> int | None:
    try:
        text = path.read_text(encoding="utf-8").strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


def lock_data_dir(data_dir: Path) -> DataDirLock:
    """Create ``data_dir`` if needed and take its server lock for this process.

    Raises
    ------
    DataDirBusy
        When another process holds the lock (its PID is named).
    DataDirUnusable
        When the data dir cannot be created or written (the path and the cause
        are named: a read-only file system, a permission, a full disk).
    """
    data_dir = Path(data_dir)
    lock_path = data_dir / LOCK_FILE
    try:
        data_dir.mkdir(parents=True, exist_ok=True)
        fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise DataDirUnusable(_unusable(data_dir, exc)) from exc
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise DataDirBusy(data_dir, _read_pid(lock_path), lock_path) from None
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        os.fsync(fd)
    except OSError as exc:
        os.close(fd)
        raise DataDirUnusable(_unusable(data_dir, exc)) from exc
    return DataDirLock(data_dir, lock_path, fd)


def _unusable(data_dir: Path, exc: OSError) -> str:
    kinds = {
        errno.EROFS: "is on a read-only file system",
        errno.EACCES: "cannot be written (permission denied)",
        errno.EPERM: "cannot be written (permission denied)",
        errno.ENOSPC: "is on a full disk",
        errno.EDQUOT: "is on a full disk (quota)",
    }
    said = kinds.get(exc.errno or 0, f"cannot be used ({exc.strerror or exc})")
    where = f" ({exc.filename})" if exc.filename and Path(exc.filename) != data_dir else ""
    return f"data dir {data_dir} {said}{where}"
