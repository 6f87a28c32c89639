"""The folder of oft_control's disk caches, their one safe way to write an entry, the checksum
an entry carries and the one way a cache folder is kept bounded.

What is cached depends only on the bytes it is keyed by (a file's SHA-256, a matrix's bytes):
an entry is never stale, only absent. The folder is ``$OFT_CACHE_DIR`` (an empty value
switches every cache off), else ``$XDG_CACHE_HOME/oft_control`` or ``~/.cache/oft_control``.
Entries are written to a temporary file and renamed into place, so concurrent runs read a
whole entry or none; an unwritable cache is skipped (the run computes what it needs). A
reader marks an entry used (`mark_used`), and `trim` drops the least recently used entries of a
folder beyond its bound.
"""

from __future__ import annotations

import logging
import os
import tempfile
from pathlib import Path

log = logging.getLogger(__name__)


def cache_root() -> Path | None:
    """The cache folder (not created here), or None when ``OFT_CACHE_DIR`` is set empty."""
    custom = os.environ.get("OFT_CACHE_DIR")
    if custom is not None:
        return Path(custom) if custom.strip() else None
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "oft_control"


def entry_path(kind: str, name: str) -> Path | None:
    """Where the entry `name` of the cache `kind` lives (None: caching is off)."""
    root = cache_root()
    return None if root is None else root / kind / name


def write_entry(path: Path, data: bytes) -> bool:
    """Write `data` to `path` atomically (temporary file, then rename); False, and nothing
    left behind, when the cache folder cannot be written."""
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name[:16]}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
        tmp = None
        return True
    except OSError as exc:
        log.debug("cache entry not written (%s): %s", path, exc)
        return False
    finally:                           # an error, Ctrl-C or any exception: no partial file
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)


CHECKSUM_BYTES = 4
"""An entry ends with the CRC-32 (as in zip and PNG files) of the bytes before it,
little-endian: a damaged entry (a flipped bit, a cut or partly written file) is never read as
a value. A checksum against accidents, not an authentication: the folder is the user's own."""


def checksum(*parts) -> bytes:
    """The `CHECKSUM_BYTES` trailer of the bytes `parts` (bytes-like), in order."""
    import zlib

    crc = 0
    for part in parts:
        crc = zlib.crc32(part, crc)
    return crc.to_bytes(CHECKSUM_BYTES, "little")


def mark_used(path: Path) -> None:
    """Stamp `path` as just used (its modification time orders `trim`); errors are ignored."""
    try:
        os.utime(path)
    except OSError:
        pass


STALE_TEMPORARY_S = 3600.0
"""A temporary file older than this (s) is a writer that was killed: `trim` removes it."""


def trim(folder: Path, pattern: str, keep: Path, max_bytes: int | None = None,
         max_entries: int | None = None) -> None:
    """Remove the least recently used entries of `folder` matching `pattern` (by modification
    time, never `keep`) until at most `max_entries` remain and their sizes sum to at most
    `max_bytes`; temporary files of writers killed long ago go first."""
    import time

    now = time.time()
    for p in folder.glob(".*.tmp"):
        try:
            if now - p.stat().st_mtime > STALE_TEMPORARY_S:
                p.unlink(missing_ok=True)
        except OSError:
            continue
    entries = []
    for p in folder.glob(pattern):
        try:
            st = p.stat()
        except OSError:                # removed meanwhile by a concurrent run
            continue
        entries.append((st.st_mtime, st.st_size, p))
    count, total = len(entries), sum(size for _, size, _ in entries)
    for _, size, p in sorted(entries, key=lambda e: e[0]):
        if (max_entries is None or count <= max_entries) and \
                (max_bytes is None or total <= max_bytes):
            break
        if p != keep:
            try:
                p.unlink(missing_ok=True)
            except OSError as exc:
                log.debug("cache entry not removed (%s): %s", p, exc)
                continue
            count, total = count - 1, total - size
