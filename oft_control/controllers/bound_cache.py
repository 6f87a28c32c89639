"""The sampled-data bounds and the sizing's factors kept on disk between runs.

The sampled loop's bounds (`stability.arm_stability_bound`, `stability.adaptation_bound`) and
the sizing into them (`sizing.scale_to_margin`, `sizing.scale_adaptation_to_margin`) bisect
over a trajectory's postures: ≈ 0.2 s for the UR5 at 1 kHz, and ≈ 0.25 s more for importing
scipy.linalg and threadpoolctl, which nothing else of a run needs. The same gains, postures,
sampler and margin always give the same answer, so `remembered` keys a call by exactly its
arguments' bytes (arrays by dtype, shape and contents, numbers by their exact repr) and by the
code that computes it (`sizing.py`, `stability.py`, this file as they were when imported,
numpy's and scipy's versions, numpy's BLAS/LAPACK build and the CPU, whose kernels OpenBLAS
picks at run time), and keeps the answer in the disk cache (`model.disk_cache`, ``$OFT_CACHE_DIR``): an entry is
never stale, only absent, and a cached call returns what the computation returned, bit for
bit. Entries are a few hundred bytes, end with a CRC-32 (`disk_cache.checksum`), and the folder
keeps the `MAX_ENTRIES` most recently used (`disk_cache.trim`).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib.util
import io
import logging
from pathlib import Path
from typing import Any

import numpy as np

from ..model.disk_cache import CHECKSUM_BYTES, checksum, entry_path, mark_used, trim, write_entry

log = logging.getLogger(__name__)

KIND = "sampled_bounds"
"""The cache folder's name under the disk cache."""
MAX_ENTRIES = 4096
"""The folder's bound, in entries (≈ 1 MB): a write beyond it drops the least recently used."""
_CODE = ("sizing.py", "stability.py", "bound_cache.py")


def _cpu() -> str:
    """The processor's model name (Linux: /proc/cpuinfo), else `platform.processor()`."""
    import platform

    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return f"{platform.machine()} {platform.processor()}"


def code_key() -> bytes:
    """The code, library builds and processor the answers depend on (part of every key)."""
    here = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for name in _CODE:
        h.update(name.encode() + b"\0" + (here / name).read_bytes())
    spec = importlib.util.find_spec("scipy")
    if spec is not None and spec.origin is not None:
        h.update((Path(spec.origin).parent / "version.py").read_bytes())
    deps = getattr(getattr(np, "__config__", None), "CONFIG", {}).get("Build Dependencies", {})
    h.update(f"numpy {np.__version__} {deps.get('blas')} {deps.get('lapack')} {_cpu()}"
             .encode())
    return h.digest()


CODE_KEY = code_key()
"""`code_key` when this module was imported (with `sizing` and `stability`): an edit made
after that is not what this process computes with, so its entries keep the old key."""


class _Unkeyable(TypeError):
    """An argument without a canonical byte form: the call is computed, not cached."""


def _feed(h, value) -> None:
    """Feed a canonical byte form of `value` into the hash `h`."""
    if isinstance(value, (np.ndarray, np.generic)):
        a = np.asarray(value)
        if a.dtype.hasobject:
            raise _Unkeyable(a.dtype)
        h.update(f"array {a.dtype.str} {a.shape}\0".encode())
        h.update(np.ascontiguousarray(a).tobytes())
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        h.update(f"{type(value).__module__}.{type(value).__qualname__}\0".encode())
        for field in dataclasses.fields(value):
            h.update(field.name.encode() + b"=")
            _feed(h, getattr(value, field.name))
    elif isinstance(value, (tuple, list)):
        h.update(f"{type(value).__name__} {len(value)}\0".encode())
        for item in value:
            _feed(h, item)
    elif value is None or isinstance(value, (bool, int, float, str)):
        h.update(f"{type(value).__name__} {value!r}\0".encode())
    else:
        raise _Unkeyable(type(value))


def call_key(func, args, kwargs) -> str | None:
    """SHA-256 of the function, its arguments and the code (None: an argument has no byte form)."""
    h = hashlib.sha256(CODE_KEY)
    h.update(f"{func.__module__}.{func.__qualname__}\0".encode())
    try:
        _feed(h, tuple(args))
        _feed(h, tuple(sorted(kwargs.items())))
    except _Unkeyable:
        return None
    return h.hexdigest()


def _read(path: Path, result_type):
    """The value of an entry, or None when it is absent or damaged (CRC-32 trailer)."""
    try:
        data = path.read_bytes()
    except OSError:
        return None
    body, crc = data[:-CHECKSUM_BYTES], data[-CHECKSUM_BYTES:]
    if len(data) <= CHECKSUM_BYTES or checksum(body) != crc:
        return None
    try:
        value = _decode(body, result_type)
    except (ValueError, KeyError, TypeError, OSError):
        return None
    mark_used(path)
    return value


def _encode(value) -> bytes:
    """An array as ``.npy`` bytes; a dataclass of numbers and arrays as ``.npz`` of its fields."""
    buffer = io.BytesIO()
    if dataclasses.is_dataclass(value):
        fields: dict[str, Any] = {f.name: np.asarray(getattr(value, f.name))
                                  for f in dataclasses.fields(value)}
        np.savez(buffer, **fields)
    else:
        np.save(buffer, np.asarray(value), allow_pickle=False)
    return buffer.getvalue()


def _decode(body: bytes, result_type):
    """Inverse of `_encode` (`result_type`: the dataclass, or None for an array)."""
    if result_type is None:
        return np.load(io.BytesIO(body), allow_pickle=False)
    with np.load(io.BytesIO(body), allow_pickle=False) as stored:
        fields = {}
        for f in dataclasses.fields(result_type):
            a = stored[f.name]
            fields[f.name] = a.item() if a.ndim == 0 else a
    return result_type(**fields)


def _write(path: Path, value) -> None:
    body = _encode(value)
    if write_entry(path, body + checksum(body)):
        trim(path.parent, "*.npy", keep=path, max_entries=MAX_ENTRIES)


def remembered(result_type=None):
    """A decorator: the function (arguments → a float array, or a `result_type` dataclass of
    numbers and arrays) with its results kept in the disk cache."""
    def decorate(func):
        @functools.wraps(func)
        def cached(*args, **kwargs):
            key = call_key(func, args, kwargs)
            path = None if key is None else entry_path(KIND, f"{key}.npy")
            if path is not None:
                value = _read(path, result_type)
                if value is not None:
                    return value
            value = func(*args, **kwargs)
            if path is not None:
                _write(path, value)
            return value
        return cached
    return decorate
