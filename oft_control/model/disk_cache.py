"""The folder of oft_control's disk caches and their one safe way to write an entry.

What is cached depends only on the bytes it is keyed by (a file's SHA-256, a matrix's bytes):
an entry is never stale, only absent. The folder is ``$OFT_CACHE_DIR`` (an empty value
switches every cache off), else ``$XDG_CACHE_HOME/oft_control`` or ``~/.cache/oft_control``.
Entries are written to a temporary file and renamed into place, so concurrent runs read a
whole entry or none; an unwritable cache is skipped (the run computes what it needs).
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
