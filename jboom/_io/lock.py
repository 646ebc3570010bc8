"""A lock on an output folder: one `jboom sweep` at a time writes into it.

The lock is an advisory `fcntl.flock` on the file `.jboom-lock` in the folder, which records
its holder (`pid`, `host`, `command`, `started`). The kernel releases a `flock` when its
holder dies, however it dies (SIGKILL included), so a lock left by a dead process is free:
the next run takes it over and says whose it was. The holder removes the file when it
releases the lock; a process that locked a file just removed checks that the path still
names the file it holds (same inode) and starts again otherwise.

A sweep shared by several processes (`jboom._studies.processes`) holds one lock per process:
process 0 holds `.jboom-lock`, process `I` the file `.jboom-lock-I` (`lock_name`). A folder
is in use while any of them is held (`lock_holder`).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import re
import time
from pathlib import Path

from .._errors import OutputFolderError
from .leftovers import host_name, owner_alive

__all__ = [
    "LOCK_NAME",
    "FolderInUseError",
    "FolderLock",
    "is_lock_name",
    "lock_holder",
    "lock_name",
    "remove_free_locks",
]

#: the lock file's name inside the locked folder
LOCK_NAME = ".jboom-lock"


def lock_name(process: int = 0) -> str:
    """The lock file of process `process` of a sweep: `.jboom-lock` for process 0,
    `.jboom-lock-I` for process `I`."""
    return LOCK_NAME if process == 0 else f"{LOCK_NAME}-{process}"


def is_lock_name(name: str) -> bool:
    """Whether `name` is a lock file's name (`lock_name` of some process)."""
    return name == LOCK_NAME or re.fullmatch(re.escape(LOCK_NAME) + r"-\d+", name) is not None


class FolderInUseError(OutputFolderError):
    """Another running process holds the lock on an output folder."""


def _describe(holder: dict | None) -> str:
    if not holder:
        return "another process (its record is not readable yet)"
    text = f"{holder.get('command', 'jboom')} (pid {holder.get('pid')} on {holder.get('host')}"
    if holder.get("started"):
        text += f", started {holder['started']}"
    return text + ")"


def _read(path: Path) -> dict | None:
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) else None


def _in_use(folder: Path, holder: dict | None) -> FolderInUseError:
    return FolderInUseError(
        f"output folder {folder} is in use by {_describe(holder)}. Nothing was written: wait "
        "for it to finish, or choose another --out."
    )


def _flock(fd: int, folder: Path, flags: int) -> bool:
    """`flock(fd, flags | LOCK_NB)`: whether it was granted. A file system that cannot lock
    is an `OSError` naming the folder."""
    try:
        fcntl.flock(fd, flags | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    except OSError as error:
        if error.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
            return False
        raise OutputFolderError(
            f"output folder {folder} cannot hold a lock ({error.strerror}): nothing was "
            "computed. Choose another --out (on a local file system)."
        ) from error
    return True


def lock_holder(folder: Path) -> dict | None:
    """The record of a running process that holds one of `folder`'s locks (`lock_name`), or
    `None` if they are free (or the folder has none). Takes nothing: it asks for a shared
    lock and releases it."""
    folder = Path(folder)
    try:
        names = sorted(p.name for p in folder.iterdir() if is_lock_name(p.name))
    except (FileNotFoundError, NotADirectoryError):
        return None
    for name in names:
        holder = _holder(folder, name)
        if holder is not None:
            return holder
    return None


def _holder(folder: Path, name: str) -> dict | None:
    path = folder / name
    try:
        fd = os.open(path, os.O_RDONLY)
    except (FileNotFoundError, NotADirectoryError):
        return None
    try:
        if _flock(fd, Path(folder), fcntl.LOCK_SH):
            fcntl.flock(fd, fcntl.LOCK_UN)
            return None
        return _read(path) or {}
    finally:
        os.close(fd)


def remove_free_locks(folder: Path) -> list[str]:
    """Remove the lock files of processes other than 0 (`lock_name`) in `folder` that no
    running process holds (left by a process that died); returns their names. Called by the
    holder of the folder's lock, `.jboom-lock`."""
    folder, removed = Path(folder), []
    for path in sorted(folder.iterdir()):
        if path.name == LOCK_NAME or not is_lock_name(path.name):
            continue
        try:
            fd = os.open(path, os.O_RDWR)
        except FileNotFoundError:
            continue
        try:
            if _flock(fd, folder, fcntl.LOCK_EX):
                path.unlink(missing_ok=True)
                removed.append(path.name)
        finally:
            os.close(fd)
    return removed


class FolderLock(contextlib.AbstractContextManager):
    """`with FolderLock(folder, "jboom sweep") as lock:` holds `folder`'s lock for the block
    (the folder must exist; `name`: the lock file's, `lock_name`). Raises `FolderInUseError` naming the holder if another running
    process holds it, or an `OSError` if the folder cannot hold a lock (not writable, or a
    file system without `flock`). `lock.previous` is the record of the dead process whose
    lock was taken over, if any."""

    def __init__(self, folder: Path, command: str, name: str = LOCK_NAME):
        self.folder = Path(folder)
        self.path = self.folder / name
        self.command = command
        self.previous: dict | None = None
        self._fd: int | None = None

    def __enter__(self) -> FolderLock:
        for _ in range(100):
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as error:
                raise OutputFolderError(
                    f"output folder {self.folder} cannot hold a lock ({error.strerror}). "
                    "Nothing was computed: choose another --out."
                ) from None
            try:
                granted = _flock(fd, self.folder, fcntl.LOCK_EX)
            except BaseException:
                os.close(fd)
                raise
            if not granted:
                os.close(fd)
                raise _in_use(self.folder, _read(self.path))
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                self._fd = fd
                break
            os.close(fd)  # released and removed meanwhile: lock the new file
        else:  # pragma: no cover - a lock changing hands a hundred times in a row
            raise _in_use(self.folder, _read(self.path))
        previous = _read(self.path)
        if previous and not owner_alive(int(previous.get("pid", -1)), previous.get("host")):
            self.previous = previous
        record = {
            "pid": os.getpid(),
            "host": host_name(),
            "command": self.command,
            "started": time.strftime("%Y-%m-%d %H:%M:%S %z"),
        }
        os.ftruncate(self._fd, 0)
        os.pwrite(self._fd, json.dumps(record).encode(), 0)
        os.fsync(self._fd)
        return self

    def __exit__(self, *exc) -> None:
        if self._fd is not None:
            with contextlib.suppress(FileNotFoundError):
                self.path.unlink()
            os.close(self._fd)
            self._fd = None

    def describe_previous(self) -> str:
        """`"took over the lock left by jboom sweep (pid N on HOST, ...), no longer running"`."""
        return f"took over the lock left by {_describe(self.previous)}, no longer running"
