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
    for name in ("base_parameters.py", "grid_cache.py"):
        h.update(name.encode() + b"\0" + (here / name).read_bytes())
    h.update(f"pinocchio {pin.__version__}/numpy {np.__version__}".encode())
    return h.digest()


def grid_key(model_text: str, columns: np.ndarray, armature: bool, q: np.ndarray,
             v: np.ndarray, a: np.ndarray) -> str:
    """SHA-256 of everything the grid Y(q, v, a)[:, :, columns] depends on."""
    h = hashlib.sha256(_code_key())
    h.update(model_text.encode())
    h.update(repr((armature, np.asarray(columns).tolist(), np.shape(q))).encode())
    for x in (q, v, a):
        h.update(np.ascontiguousarray(x, dtype=float).tobytes())
    return h.hexdigest()


def _path(key: str) -> Path | None:
    from ..model.disk_cache import entry_path

    return entry_path(KIND, f"{key}.npy")


def load_grid(key: str, shape: tuple[int, ...]) -> np.ndarray | None:
    """The cached grid of `key` (None when absent, unreadable or not of `shape`, float64)."""
    path = _path(key)
    if path is None or not path.is_file():
        return None
    try:
        y = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        log.debug("regressor grid entry %s unreadable: %s", path, exc)
        return None
    if y.shape != tuple(shape) or y.dtype != np.float64:
        return None
    try:
        os.utime(path)                 # recently used: kept by the folder's bound
    except OSError:
        pass
    return y


def store_grid(key: str, y: np.ndarray) -> None:
    """Keep `y` under `key` (atomically; nothing when the cache is off or unwritable), then
    drop the least recently used entries beyond `MAX_CACHE_BYTES`."""
    import io

    from ..model.disk_cache import write_entry

    path = _path(key)
    if path is None or y.nbytes > MAX_CACHE_BYTES // 2:
        return
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(y, dtype=np.float64), allow_pickle=False)
    if write_entry(path, buf.getvalue()):
        _trim(path.parent, keep=path)


def _trim(folder: Path, keep: Path) -> None:
    """Remove the oldest entries (by modification time) until the folder fits."""
    entries = []
    for p in folder.glob("*.npy"):
        try:
            st = p.stat()
        except OSError:                # removed meanwhile by a concurrent run
            continue
        entries.append((st.st_mtime, st.st_size, p))
    total = sum(size for _, size, _ in entries)
    for _, size, p in sorted(entries, key=lambda e: e[0]):
        if total <= MAX_CACHE_BYTES:
            break
        if p != keep:
            p.unlink(missing_ok=True)
            total -= size
