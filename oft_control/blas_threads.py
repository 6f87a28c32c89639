"""Small dense linear algebra on one BLAS thread.

oft's own matrices are small (the sampled loop's 3n to 4n rows, an identification's few dozen
columns): on them BLAS/LAPACK threads only contend (a 92 × 92 `eigvals` took 4× the CPU time
with the default threads as with one; an identification's SVDs up to 40× the wall time on a
loaded machine). `one_blas_thread` runs a function with every loaded BLAS and OpenMP library
on one thread; the answers do not change. threadpoolctl limits the libraries loaded when the
limit is set, so scipy's own BLAS (a second OpenBLAS beside numpy's) is loaded first.

A library has one thread count for the process, so calls may nest and may come from several
threads: the first one in sets the limit, the last one out restores what it found. (Set from
a thread other than the main one, scipy's OpenBLAS was seen to keep its count: the limit then
only saves less; the answers are the same either way.)
"""

from __future__ import annotations

import functools
import threading
from typing import Any

_lock = threading.Lock()
_depth = 0
_limiter: Any = None


def one_blas_thread(func):
    """`func` run with one BLAS/LAPACK thread (a decorator)."""
    @functools.wraps(func)
    def limited(*args, **kwargs):
        _enter()
        try:
            return func(*args, **kwargs)
        finally:
            _leave()
    return limited


def _enter() -> None:
    global _depth, _limiter
    with _lock:
        if _depth == 0:
            import scipy.linalg  # noqa: F401  (scipy's BLAS, loaded before the limit below)
            from threadpoolctl import threadpool_limits

            _limiter = threadpool_limits(1)
        _depth += 1


def _leave() -> None:
    global _depth, _limiter
    with _lock:
        _depth -= 1
        if _depth == 0 and _limiter is not None:
            _limiter.restore_original_limits()
            _limiter = None
