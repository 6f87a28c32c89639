"""Keeping numba's on-disk cache of the compiled loop true to today's source.

numba re-compiles a cached function only when *its own* source file changes (it stamps the
file's time and size), not when a compiled function it calls, defined in another file, changes:
the kernel of `simulation/kernels/` would go on running the friction law of an older
`model/friction.py` — a silently wrong answer after an upgrade or an edit. `drop_stale` keys the
cache of every file that holds compiled code on one digest of all of them: when any of them
changed, the cached machine code of those files is removed before anything is loaded, and the
next call compiles afresh (≈ 10 s once).
"""

from __future__ import annotations

import functools
import hashlib
import os
import types
from pathlib import Path

COMPILED_SOURCES = ("model/friction_terms.py", "model/friction_law.py",
                    "simulation/kernels/layout.py", "simulation/kernels/law.py",
                    "simulation/kernels/observe.py", "simulation/kernels/steps.py",
                    "simulation/kernels/sample.py", "results/accumulators.py",
                    "results/metrics.py")
"""Files of the package (relative to it) whose functions numba compiles and caches, and
`results/metrics.py`, whose accumulator columns the compiled code bakes in."""

_MARKER = ".oft-sources.sha256"


def sources_digest(root: Path, sources: tuple[str, ...]) -> str:
    """SHA-256 of the names and bytes of `sources` under `root`."""
    h = hashlib.sha256()
    for rel in sources:
        h.update(rel.encode() + b"\0" + (root / rel).read_bytes() + b"\0")
    return h.hexdigest()


def cache_dir(source: Path) -> Path | None:
    """The folder numba caches the functions of `source` in (as numba's own locators find it),
    or None when it has none (e.g. nowhere writable)."""
    from numba.core import caching

    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl")  # noqa: B009
    code = compile("def f():\n    pass\n", str(source), "exec").co_consts[0]
    probe = types.FunctionType(code, {})
    for locator_class in impl._locator_classes:
        locator = locator_class.from_function(probe, str(source))
        if locator is not None:
            return Path(locator.get_cache_path())
    return None


def drop_stale(root: Path, sources: tuple[str, ...]) -> list[Path]:
    """Remove numba's cached files of `sources` whose marker does not hold today's digest of
    all `sources`, then write the marker; returns the files removed."""
    digest = sources_digest(root, sources)
    removed: list[Path] = []
    for rel in sources:
        source = root / rel
        folder = cache_dir(source)
        if folder is None or not folder.is_dir():
            continue
        marker = folder / f"{source.stem}{_MARKER}"
        try:
            if marker.read_text() == digest:
                continue
        except OSError:
            pass
        for f in folder.glob(f"{source.stem}.*.nb[ic]"):
            try:
                f.unlink()
                removed.append(f)
            except FileNotFoundError:   # another process removed it first
                pass
        tmp = folder / f".{marker.name}.{os.getpid()}"
        try:
            tmp.write_text(digest)
            os.replace(tmp, marker)
        except OSError:                 # read-only cache folder: numba will not write either
            tmp.unlink(missing_ok=True)
    return removed


@functools.cache
def ensure_fresh() -> None:
    """`drop_stale` for the package's `COMPILED_SOURCES`, once per process before the first
    compiled call (`model/friction.py` calls it on import); numba's BLAS check is then served
    without importing all of scipy.linalg (`_numba_start.load_cython_blas`)."""
    from ._numba_start import load_cython_blas

    drop_stale(Path(__file__).resolve().parent, COMPILED_SOURCES)
    load_cython_blas()
