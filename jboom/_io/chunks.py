"""A sweep's chunk files: written with a checksum of their contents, verified when read.

A chunk file `chunks/chunk-NNNNN.npz` (uncompressed `np.savez`) holds the point indices
`index`, one array per field of the points' results (leading axis: the points), the sweep's
configuration hash `__config_hash__`, and `__sha256__`: the SHA-256 of every other entry's
name, dtype, shape and bytes, in name order. `load_chunk` accepts a file only if it reads as
such an archive, its checksum matches, it belongs to this configuration, it holds the points
expected and exactly the fields expected, each with one row per point. Anything else (a
truncated or zero-length file, a flipped byte, another sweep's chunk, a file of an older
format) is a `ChunkError` saying why; `set_aside` moves such a file to `chunks/damaged/`, so
the runner computes the chunk again.
"""

from __future__ import annotations

import hashlib
import io
import os
from pathlib import Path

import numpy as np

from .._errors import JboomError
from .files import write_atomic

__all__ = ["ChunkError", "chunk_bytes", "load_chunk", "save_chunk", "set_aside"]

_CHECKSUM = "__sha256__"
_CONFIG = "__config_hash__"
#: the folder (inside `chunks/`) that damaged or foreign chunk files are moved to
DAMAGED = "damaged"


class ChunkError(JboomError, ValueError):
    """A chunk file that is damaged, or not this sweep's: the message says why."""


def _digest(arrays: dict[str, np.ndarray]) -> str:
    digest = hashlib.sha256()
    for name in sorted(arrays):
        array = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}\0{array.dtype.str}\0{array.shape}\0".encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


def chunk_bytes(index: np.ndarray, fields: dict[str, np.ndarray], config_hash: str) -> bytes:
    """The bytes of the chunk file of the points `index` with their `fields`."""
    arrays = {"index": np.asarray(index), **{k: np.asarray(v) for k, v in fields.items()}}
    arrays[_CONFIG] = np.asarray(config_hash)
    arrays[_CHECKSUM] = np.asarray(_digest(arrays))
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def save_chunk(path: Path, index, fields: dict[str, np.ndarray], config_hash: str) -> None:
    """Write the chunk file `path` atomically (`write_atomic`)."""
    write_atomic(path, chunk_bytes(index, fields, config_hash))


def _read(path: Path) -> dict[str, np.ndarray]:
    content = path.read_bytes()
    if not content:
        raise ChunkError("it is empty, 0 bytes")
    try:
        with np.load(io.BytesIO(content), allow_pickle=False) as data:
            return {name: data[name] for name in data.files}
    except Exception as error:  # noqa: BLE001 - whatever a damaged archive raises
        raise ChunkError(
            f"it is not a readable .npz archive, {type(error).__name__}: {error}"
        ) from None


def load_chunk(path: Path, index, config_hash: str, names) -> dict[str, np.ndarray]:
    """The fields of the chunk file `path` (field name -> array), verified: it must hold the
    points `index` of the sweep with hash `config_hash`, and exactly the fields `names`, each
    with one row per point. Raises `ChunkError` saying what is wrong otherwise."""
    path, index = Path(path), np.asarray(index)
    arrays = _read(path)
    checksum = arrays.pop(_CHECKSUM, None)
    if checksum is None or checksum.shape != () or checksum.dtype.kind != "U":
        raise ChunkError("it has no checksum: not written by this version of jboom")
    if str(checksum) != _digest(arrays):
        raise ChunkError("its checksum does not match its contents")
    stored_hash = str(arrays.pop(_CONFIG, ""))
    if stored_hash != config_hash:
        raise ChunkError(f"it was written for another sweep, config hash {stored_hash!r}")
    stored = arrays.pop("index", None)
    if stored is None or not np.array_equal(stored, index):
        raise ChunkError("it holds other points than this chunk's")
    missing, extra = sorted(set(names) - set(arrays)), sorted(set(arrays) - set(names))
    if missing or extra:
        raise ChunkError(
            f"its fields differ from a sweep point's: missing {missing}, extra {extra}"
        )
    short = sorted(k for k, v in arrays.items() if v.ndim == 0 or v.shape[0] != index.size)
    if short:
        raise ChunkError(f"its fields {short} do not hold one row per point")
    return arrays


def set_aside(path: Path) -> Path:
    """Move the chunk file `path` to the `damaged/` folder beside it (without replacing an
    earlier file of that name there); returns its new path."""
    path = Path(path)
    folder = path.parent / DAMAGED
    folder.mkdir(exist_ok=True)
    target, n = folder / path.name, 1
    while target.exists():
        target, n = folder / f"{path.name}.{n}", n + 1
    os.replace(path, target)
    return target
