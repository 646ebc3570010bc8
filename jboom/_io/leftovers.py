"""Temporary names that say which process made them, and the cleaning of those left behind.

Every temporary file or folder jboom writes on the way to a result carries its owner in its
name: `TAG = PID@HOST-XXXXXXXX` (8 hex digits):

- `.NAME.partial-TAG/`: the staging folder of an output folder `NAME` (`write_directory`);
- `.NAME.old-TAG/`: the previous `NAME`, moved aside while the new one is renamed into place;
- `.NAME.TAG.tmp`: a file `NAME` being written (`write_atomic`).

A process killed at the wrong moment leaves them behind. The next write into the same place
removes those whose owner is gone: same host and no such process (`owner_alive`); a
leftover of a running process (or of one on another host) is kept. Names in the format
`tempfile` made before owners were recorded (8 characters of `[a-z0-9_]`, no tag) are
treated as left behind. Any other name, however similar, is a user's and is kept.
"""

from __future__ import annotations

import os
import re
import secrets
import shutil
import socket
from pathlib import Path

__all__ = [
    "clean_folder_leftovers",
    "clean_file_leftovers",
    "host_name",
    "is_temporary",
    "owner_alive",
    "owner_tag",
]

_TAG = r"(?P<pid>\d+)@(?P<host>[A-Za-z0-9.-]*)-[0-9a-f]{8}"
_ANY_TAG = r"\d+@[A-Za-z0-9.-]*-[0-9a-f]{8}"
_LEGACY = r"[a-z0-9_]{8}"


def host_name() -> str:
    """This host's name, restricted to letters, digits, dots and hyphens."""
    return re.sub(r"[^A-Za-z0-9.-]", "-", socket.gethostname())


def owner_tag() -> str:
    """A fresh `PID@HOST-XXXXXXXX` naming this process as the owner of a temporary path."""
    return f"{os.getpid()}@{host_name()}-{secrets.token_hex(4)}"


def owner_alive(pid: int, host: str) -> bool:
    """Whether process `pid` may still be running: always true for another host (it cannot be
    checked from here); on this host, whether a process with that id exists."""
    if host != host_name():
        return True
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def is_temporary(name: str) -> bool:
    """Whether `name` is one of jboom's tagged temporary names (`.NAME.TAG.tmp`,
    `.NAME.partial-TAG`, `.NAME.old-TAG`), whoever its owner."""
    return re.match(rf"^\..+(?:\.{_ANY_TAG}\.tmp|\.(?:partial|old)-{_ANY_TAG})$", name) is not None


def _stale(match: re.Match | None) -> bool:
    if match is None:
        return False
    if match.group("pid") is None:  # the untagged format of tempfile
        return True
    return not owner_alive(int(match.group("pid")), match.group("host"))


def _pattern(head: str, tail: str = "") -> re.Pattern:
    return re.compile(rf"^{head}(?:{_TAG}|{_LEGACY}){tail}$")


def clean_folder_leftovers(out: Path) -> list[Path]:
    """Remove the stale `.NAME.partial-*` and `.NAME.old-*` folders beside the output folder
    `out` (`NAME = out.name`). A stale `.old-*` folder holds the previous `out` when the
    process died between moving it aside and renaming the new one in: if `out` is missing
    then, the previous folder is put back instead of being removed. Returns the paths
    removed or restored."""
    out = Path(out)
    parent = out.parent
    if not parent.is_dir():
        return []
    name = re.escape(out.name)
    patterns = {
        "partial": _pattern(rf"\.{name}\.partial-"),
        "old": _pattern(rf"\.{name}\.old-"),
    }
    cleaned = []
    for entry in sorted(parent.iterdir()):
        kind = next((k for k, p in patterns.items() if p.match(entry.name)), None)
        if kind is None or not entry.is_dir() or entry.is_symlink():
            continue
        if not _stale(patterns[kind].match(entry.name)):
            continue
        previous = entry / out.name
        if kind == "old" and previous.is_dir() and not out.exists():
            os.replace(previous, out)
        shutil.rmtree(entry, ignore_errors=True)
        cleaned.append(entry)
    return cleaned


def clean_file_leftovers(folder: Path, names) -> list[Path]:
    """Remove the stale temporary files `.NAME.*.tmp` of `write_atomic` in `folder`, for each
    file name `NAME` in `names` (a name or a regular expression matching whole names, e.g.
    `chunk-\\d{5}\\.npz`). Returns the paths removed."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    alternatives = "|".join(f"(?:{n})" for n in names)
    pattern = _pattern(rf"\.(?:{alternatives})\.", r"\.tmp")
    removed = []
    for entry in sorted(folder.iterdir()):
        if entry.is_file() and not entry.is_symlink() and _stale(pattern.match(entry.name)):
            entry.unlink(missing_ok=True)
            removed.append(entry)
    return removed
