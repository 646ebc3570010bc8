"""Writing results: a whole output folder appears at once, or not at all."""

from __future__ import annotations

import io
import json
import os
import shutil
from pathlib import Path

import numpy as np

from .._errors import OutputFolderError
from .folders import holds_working_folder, working_folder_message
from .leftovers import clean_folder_leftovers, owner_tag

__all__ = [
    "json_bytes",
    "npz_bytes",
    "replace_marked_section",
    "write_atomic",
    "write_benchmark",
    "write_directory",
    "write_experiment",
]


def _default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"cannot write {type(value).__name__} to JSON")


def json_bytes(obj) -> bytes:
    """`obj` as indented JSON bytes ending in a newline; NumPy scalars and arrays become
    numbers and lists."""
    return (json.dumps(obj, indent=2, sort_keys=False, default=_default) + "\n").encode()


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """`arrays` (name -> array) as the bytes of an uncompressed `.npz` file (`np.savez`)."""
    buffer = io.BytesIO()
    np.savez(buffer, **{k: np.asarray(v) for k, v in arrays.items()})
    return buffer.getvalue()


def write_directory(out: Path, files: dict[str, bytes]) -> list[Path]:
    """Write `files` (relative path -> content) as the folder `out`, atomically.

    Everything is written into a fresh sibling folder `.NAME.partial-TAG` first; only when all
    of it is on disk is it renamed into place (replacing a previous `out`, moved aside to
    `.NAME.old-TAG` meanwhile). An interrupted run leaves `out` as it was; the next call for
    the same `out` removes what a dead process left of these (`jboom._io.leftovers`). Whether
    `out` may be replaced is the caller's decision (`jboom._io.folders.check_output_folder`).
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"output path {out} exists and is not a folder; choose another --out")
    if out.exists() and holds_working_folder(out):
        raise OutputFolderError(working_folder_message(out, "write_directory"))
    given, out = Path(out), Path(os.path.abspath(out))
    out.parent.mkdir(parents=True, exist_ok=True)
    clean_folder_leftovers(out)
    staging = out.parent / f".{out.name}.partial-{owner_tag()}"
    staging.mkdir()
    retired = None
    try:
        for name, content in files.items():
            path = staging / name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(content)
            with open(path, "rb+") as handle:
                os.fsync(handle.fileno())
        if out.exists():
            retired = out.parent / f".{out.name}.old-{owner_tag()}"
            retired.mkdir()
            os.replace(out, retired / out.name)
        os.replace(staging, out)
    except BaseException as error:
        if retired is not None and (retired / out.name).exists() and not out.exists():
            os.replace(retired / out.name, out)  # the previous folder back in place
        shutil.rmtree(staging, ignore_errors=True)
        if retired is not None:
            shutil.rmtree(retired, ignore_errors=True)
        if isinstance(error, OSError) and error.errno is not None:
            raise OSError(error.errno, f"{error.strerror}; not written", str(out)) from error
        raise
    if retired is not None:
        shutil.rmtree(retired, ignore_errors=True)
    return [given / name for name in files]


def write_experiment(
    out: Path,
    *,
    results,
    arrays: dict[str, np.ndarray],
    config,
    provenance: dict,
    figures: dict[str, bytes],
    docs_figures: Path | None = None,
) -> Path:
    """Write an experiment's standard outputs as the folder `out`, atomically:
    `results.json`, `arrays.npz`, `config.json`, `provenance.json` and the PNG `figures`.
    With `docs_figures`, also copy the figures there (for the docs pages)."""
    out = Path(out)
    files = {
        "results.json": json_bytes(results),
        "arrays.npz": npz_bytes(arrays),
        "config.json": json_bytes(config),
        "provenance.json": json_bytes(provenance),
        **figures,
    }
    write_directory(out, files)
    if docs_figures is not None:
        docs_figures.mkdir(parents=True, exist_ok=True)
        for name in figures:
            shutil.copyfile(out / name, docs_figures / name)
    return out


def replace_marked_section(path, begin: str, end: str, text: str) -> None:
    """Replace the part of the text file `path` from the marker `begin` to the marker `end`
    (both included) by `text` (which should hold both markers again), atomically. Benchmarks
    use it to rewrite their tables in the docs."""
    path = Path(path)
    content = path.read_text()
    if content.count(begin) != 1 or content.count(end) != 1:
        raise ValueError(f"{path} must hold exactly one {begin!r} and one {end!r}")
    head, rest = content.split(begin)
    _, tail = rest.split(end)
    partial = path.with_name(f".{path.name}.partial")
    partial.write_text(head + text + tail)
    os.replace(partial, path)


def write_benchmark(out, report: dict, table: str, docs: Path | None = None, name: str = ""):
    """Write a benchmark's `report` (with its `"provenance"`) and markdown `table` as the folder
    `out` (`benchmark.json`, `provenance.json`, `table.md`, atomically), and with `docs` (a
    markdown file) also put `table` between its `<!-- NAME:begin -->` and
    `<!-- NAME:end -->` markers."""
    write_directory(
        out,
        {
            "benchmark.json": json_bytes(report),
            "provenance.json": json_bytes(report["provenance"]),
            "table.md": table.encode(),
        },
    )
    if docs is not None:
        begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
        replace_marked_section(docs, begin, end, f"{begin}\n{table}\n{end}")


def write_atomic(path: Path, content: bytes) -> None:
    """Write `content` to `path` through a synced temporary file in the same folder and an
    `os.replace`: a reader (or a resumed run) sees the whole file or none. The temporary file
    is `.NAME.TAG.tmp` (`jboom._io.leftovers`)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.parent / f".{path.name}.{owner_tag()}.tmp"
    handle = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        with os.fdopen(handle, "wb") as file:
            file.write(content)
            file.flush()
            os.fsync(file.fileno())
        os.chmod(temporary, 0o644)
        os.replace(temporary, path)
    except BaseException as error:
        Path(temporary).unlink(missing_ok=True)
        if isinstance(error, OSError) and error.errno is not None:
            raise OSError(error.errno, f"{error.strerror}; not written", str(path)) from error
        raise
