"""Which output folders a command may write into, decided before anything is computed.

A command's `--out` folder is taken when it is

- missing, or empty;
- a result of the same command, recognised by the record jboom writes there: `manifest.json`
  (`{"command": "optimize", "files": [...]}`) for `jboom optimize` and `jboom design`, whose
  folder is replaced
  as a whole and so must hold nothing but the files it lists; `sweep.json` (the
  configuration and its hash) for `jboom sweep`, which resumes in it (its own checks then
  compare the hashes);

and anything else (a user's files, a result of the other command, a file) is refused with an
`OutputFolderError` naming the folder and what it holds, unless `overwrite` is given. A
folder in use by a running sweep (its lock, `jboom._io.lock`) is refused even then.
`jboom optimize` replaces its folder by a rename, so it refuses the current working folder
(`--out .`) or one holding it, and first removes (or, for a previous folder moved aside,
restores) what a killed write left beside it (`jboom._io.leftovers`). The folder (or the
nearest folder above it that exists) must be writable: a temporary entry is made and removed
there.

This module imports neither NumPy nor JAX: the command line runs these checks first.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from .._errors import OutputFolderError
from .leftovers import clean_folder_leftovers, is_temporary, owner_tag
from .lock import FolderInUseError, is_lock_name, lock_holder

__all__ = [
    "MANIFEST",
    "check_output_folder",
    "check_writable",
    "clear_folder",
    "folder_kind",
    "holds_working_folder",
    "manifest_bytes",
]

#: the record of a `jboom optimize` (or `jboom design`) folder: the command and its files
MANIFEST = "manifest.json"
#: the commands that replace their folder as a whole, recorded by a manifest
REPLACING_COMMANDS = ("optimize", "design")
#: the record of a `jboom sweep` folder (`jboom._studies.sweep`)
SWEEP_RECORD = "sweep.json"
#: what `jboom optimize` wrote before its folders held a manifest
_OPTIMIZE_FILES = {"summary.json", "config.json", "provenance.json", "arrays.npz", "overview.png"}
#: how many entries a message names
_SHOWN = 5


def manifest_bytes(command: str, names) -> bytes:
    """The manifest of a folder that `command` (`"optimize"`, `"design"`) writes with the files `names`."""
    names = sorted({*names, MANIFEST})
    return (json.dumps({"command": command, "files": names}, indent=2) + "\n").encode()


def _entries(out: Path) -> list[str]:
    """The names in `out`, its lock files and jboom's temporary entries left out; folders end
    in `/`."""
    return sorted(
        p.name + ("/" if p.is_dir() and not p.is_symlink() else "")
        for p in out.iterdir()
        if not is_lock_name(p.name) and not is_temporary(p.name)
    )


def _record(path: Path) -> dict | None:
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) else None


def folder_kind(out: Path) -> tuple[str, list[str]]:
    """What the output path `out` is: `"missing"`, `"file"`, `"empty"`, `"optimize"` or
    `"design"` (a `jboom optimize` or `jboom design` result and nothing else), `"sweep"` (a folder with a `sweep.json`
    record) or `"other"`, with its entries (`_entries`; for `"other"` those that no
    recognised result explains)."""
    out = Path(out)
    if not out.exists() and not out.is_symlink():
        return "missing", []
    if not out.is_dir():
        return "file", []
    entries = _entries(out)
    if not entries:
        return "empty", []
    names = set(entries)
    if SWEEP_RECORD in names:
        record = _record(out / SWEEP_RECORD)
        if record is not None and "config_hash" in record:
            return "sweep", entries
    manifest = _record(out / MANIFEST) if MANIFEST in names else None
    command = "optimize"
    if manifest is not None and manifest.get("command") in REPLACING_COMMANDS:
        listed = set(manifest.get("files", [])) | {MANIFEST}
        command = manifest["command"]
    elif MANIFEST not in names and {"summary.json", "config.json"} <= names:
        listed = _OPTIMIZE_FILES
    else:
        return "other", entries
    extra = sorted(names - listed)
    return (command, entries) if not extra else ("other", extra)


def _listing(entries: list[str], total: int | None = None) -> str:
    total = len(entries) if total is None else total
    shown = ", ".join(entries[:_SHOWN]) + (", ..." if len(entries) > _SHOWN else "")
    return f"{total} entr{'y' if total == 1 else 'ies'}: {shown}"


def _refusal(out: Path, command: str, kind: str, entries: list[str], total: int) -> str:
    if kind == "file":
        what = "is a file, not a folder"
    elif kind in ("optimize", "sweep", "design"):
        what = f"holds a jboom {kind} result ({_listing(entries)}), which jboom {command} "
        what += "does not replace"
    elif total > len(entries):
        what = f"holds a jboom optimize result and {_listing(entries)} besides"
    else:
        what = f"holds files that are not a jboom {command} result ({_listing(entries)})"
    fix = (
        "choose another --out"
        if kind == "file"
        else (
            "choose another --out, or pass --overwrite to replace the folder and everything in it"
        )
    )
    return f"output folder {out} {what}. Nothing was computed or written: {fix}."


def holds_working_folder(out: Path) -> bool:
    """Whether the folder `out` is the current working folder or holds it."""
    here, target = Path.cwd().resolve(), out.resolve()
    return here == target or target in here.parents


def working_folder_message(out: Path, what: str) -> str:
    """The refusal of the current folder (or one holding it) as a folder `what` replaces."""
    return (
        f"--out {out} is the current folder (or holds it), which {what} would replace as a "
        "whole. Nothing was computed or written: choose a folder inside it, e.g. --out "
        "results/run."
    )


def _probe(folder: Path) -> None:
    """Make and remove a temporary folder in `folder`: an `OSError` if it is not writable."""
    probe = folder / f".jboom-probe.partial-{owner_tag()}"
    probe.mkdir()
    probe.rmdir()


def check_writable(out: Path) -> None:
    """Check that `out`, or the nearest folder above it that exists, can take new entries;
    raise an `OutputFolderError` naming it otherwise."""
    target = Path(out).absolute()
    while not target.exists():
        target = target.parent
    try:
        _probe(target)
    except OSError as error:
        reason = error.strerror or str(error)
        where = "output folder" if target == Path(out).absolute() else "folder above --out"
        raise OutputFolderError(
            f"{where} {target} is not writable ({reason}). Nothing was computed or written: "
            "choose another --out."
        ) from None


def check_output_folder(out: Path, command: str, overwrite: bool = False) -> str:
    """Check that the command `command` (`"optimize"`, `"design"` or `"sweep"`) may write its result into
    `out` (the rules of this module), before anything is computed. Returns the folder's kind
    (`folder_kind`); raises an `OutputFolderError` naming the folder and what it holds."""
    out = Path(out)
    if command in REPLACING_COMMANDS:  # a folder a killed write left aside goes back first
        clean_folder_leftovers(out)
    kind, entries = folder_kind(out)
    if kind == "file":
        raise OutputFolderError(_refusal(out, command, kind, entries, 0))
    if kind != "missing":
        holder = lock_holder(out)
        if holder is not None:
            raise FolderInUseError(
                f"output folder {out} is in use by a running "
                f"{holder.get('command', 'jboom')} (pid {holder.get('pid')} on "
                f"{holder.get('host')}). Nothing was computed or written: wait for it to "
                "finish, or choose another --out."
            )
    if command in REPLACING_COMMANDS and out.exists() and holds_working_folder(out):
        raise OutputFolderError(working_folder_message(out, f"jboom {command}"))
    if kind not in ("missing", "empty", command) and not overwrite:
        total = len(_entries(out))
        raise OutputFolderError(_refusal(out, command, kind, entries, total))
    check_writable(out)
    if out.is_dir():
        for sub in (out / "chunks",) if command == "sweep" else ():
            if sub.is_dir():
                check_writable(sub)
    return kind


def clear_folder(out: Path) -> None:
    """Remove everything in the folder `out` but its lock files (`--overwrite`)."""
    for entry in Path(out).iterdir():
        if is_lock_name(entry.name):
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)
        else:
            entry.unlink()
