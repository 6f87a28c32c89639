"""The regressor along a trajectory's time grid, kept on disk between runs.

A run's reference precompute evaluates Y(q_d, q̇_d, q̈_d) at every step and half-step
(40 005 Pinocchio calls for a 20 s run at 1 ms: ≈ 0.55 s for the UR5). What it returns depends
only on the arm's kinematic model, the base columns and the desired (q, q̇, q̈) on the grid, so
the entry is keyed by exactly those bytes — the Pinocchio model serialised whole, the columns,
the three arrays — and by the code that computes it (this package's regressor file, Pinocchio's
and numpy's versions): an edited URDF, another trajectory, duration or step is another key, so
an entry is never stale, only absent. Entries live in the disk cache (`model.disk_cache`,
``$OFT_CACHE_DIR``), are written whole or not at all, and the folder is kept under
`MAX_CACHE_BYTES` by dropping the least recently used entries.
"""

from __future__ import annotations

import functools
import hashlib
import logging
import os
from pathlib import Path

import numpy as np

from ..model.disk_cache import (
    CHECKSUM_BYTES,
    STALE_TEMPORARY_S,  # noqa: F401  (the trim's age of a killed writer's file)
    checksum,
    entry_path,
    mark_used,
    trim,
    write_entry,
)

log = logging.getLogger(__name__)

KIND = "regressor_grid"
"""The cache folder's name under the disk cache."""
MIN_POINTS = 2000
"""Grids shorter than this are computed (≈ 30 ms for the UR5), not cached."""
MAX_CACHE_BYTES = 1 << 30
"""The folder's bound (1 GiB; a 20 s UR5 grid is ≈ 69 MB)."""


@functools.cache
def _code_key() -> bytes:
    """The code and library versions the grid depends on (part of every key)."""
    import pinocchio as pin

    here = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for name in ("base.py", "base_parameters.py", "grid_cache.py"):
        h.update(name.encode() + b"\0" + (here / name).read_bytes())
    h.update(f"pinocchio {pin.__version__}/numpy {np.__version__}".encode())
    return h.digest()


def grid_key(model_text: str, columns: np.ndarray, armature: bool, q: np.ndarray,
             v: np.ndarray, a: np.ndarray, regressor: str = "") -> str:
    """SHA-256 of everything the grid Y(q, v, a)[:, :, columns] depends on (`regressor`: the
    class that computes it, so that a subclass with its own columns has its own entries)."""
    h = hashlib.sha256(_code_key())
    h.update(model_text.encode())
    h.update(repr((regressor, armature, np.asarray(columns).tolist(), np.shape(q))).encode())
    for x in (q, v, a):
        h.update(np.ascontiguousarray(x, dtype=float).tobytes())
    return h.hexdigest()


def _path(key: str) -> Path | None:
    return entry_path(KIND, f"{key}.npy")


DIGEST_BYTES = CHECKSUM_BYTES
"""Each entry ends with the CRC-32 of the ``.npy`` bytes before it (`disk_cache.checksum`): a
damaged entry is never read as a grid."""


def load_grid(key: str, shape: tuple[int, ...]) -> np.ndarray | None:
    """The cached grid of `key` (None when absent, damaged, or not of `shape`, float64). The
    header is read first: an entry of another shape or size is refused before its data."""
    path = _path(key)
    if path is None or not path.is_file():
        return None
    count = int(np.prod(shape))
    try:
        with open(path, "rb") as f:
            version = np.lib.format.read_magic(f)
            if version == (1, 0):
                found, fortran, dtype = np.lib.format.read_array_header_1_0(f)
            elif version == (2, 0):
                found, fortran, dtype = np.lib.format.read_array_header_2_0(f)
            else:
                return None
            offset = f.tell()
            if (tuple(found) != tuple(shape) or fortran or dtype != np.float64
                    or os.fstat(f.fileno()).st_size != offset + 8 * count + DIGEST_BYTES):
                return None
            data = np.empty(8 * count + DIGEST_BYTES, dtype=np.uint8)
            if f.readinto(data.data) != data.size:
                return None
            f.seek(0)
            head = f.read(offset)
    except (OSError, ValueError, EOFError) as exc:
        log.debug("regressor grid entry %s unreadable: %s", path, exc)
        return None
    if checksum(head, data[:-DIGEST_BYTES]) != data[-DIGEST_BYTES:].tobytes():
        log.debug("regressor grid entry %s damaged (checksum differs): ignored", path)
        return None
    mark_used(path)                    # recently used: kept by the folder's bound
    return data[:-DIGEST_BYTES].view(np.float64).reshape(shape)


def store_grid(key: str, y: np.ndarray) -> None:
    """Keep `y` under `key` (atomically; nothing when the cache is off or unwritable), then
    drop the least recently used entries beyond `MAX_CACHE_BYTES`."""
    import io

    path = _path(key)
    if path is None or y.nbytes > MAX_CACHE_BYTES // 2:
        return
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(y, dtype=np.float64), allow_pickle=False)
    buf.write(checksum(buf.getbuffer()))
    if write_entry(path, buf.getvalue()):
        trim(path.parent, "*.npy", keep=path, max_bytes=MAX_CACHE_BYTES)
