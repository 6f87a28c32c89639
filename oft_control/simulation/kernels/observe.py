"""What the compiled loop records of a step: the log row and the metric accumulators."""

from __future__ import annotations

import numpy as np
from numba import njit

from ...results.accumulators import accumulate_sample
from .law import _wo
from .layout import (
    K_AFTER,
    K_FINAL,
    NZ,
    O_LOG,
    O_LOGK,
    O_MET,
    O_REF,
    S_TOL,
    W_NROW,
    W_Q,
    W_TC,
    W_TX,
    W_V,
    W_Z,
    WL,
    WM,
    WR,
    B,
    N,
)


@njit(cache=True)
def _log_row(ci, f, w, b, k, o_tc, lim, o_qm, blank):
    """Append log row of step k for member b (τ_cmd from o_tc and its clip as τ_a, or NaN
    when `blank`)."""
    n, nz, nb = ci[N], ci[NZ], ci[B]
    row = int(f[w + _wo(ci, W_NROW)])
    lg = ci[O_LOG] + (row * nb + b) * ci[WL]
    oq, ov, oz = w + _wo(ci, W_Q), w + _wo(ci, W_V), w + _wo(ci, W_Z)
    for j in range(n):
        f[lg + j] = f[oq + j]
        f[lg + n + j] = f[ov + j]
        f[lg + 2 * n + nz + j] = np.nan if blank else f[o_tc + j]
        f[lg + 3 * n + nz + j] = (np.nan if blank else
                                  min(max(f[o_tc + j], -f[lim + j]), f[lim + j]))
        f[lg + 4 * n + nz + j] = f[o_qm + j]
    for j in range(nz):
        f[lg + 2 * n + j] = f[oz + j]
    f[ci[O_LOGK] + row * nb + b] = k
    f[w + _wo(ci, W_NROW)] = row + 1


@njit(cache=True)
def _accumulate(ci, f, w, b, k, lim):
    """The metrics of step k for member b (`accumulators.accumulate_sample`, the numpy loop's
    arithmetic too): q̃ = q_d(t_k) − q, τ_cmd in the work row and τ_a = sat(τ_cmd), written
    to the scratch τ of the work row first (free at the step start)."""
    n = ci[N]
    otc, otx = w + _wo(ci, W_TC), w + _wo(ci, W_TX)
    for j in range(n):
        f[otx + j] = min(max(f[otc + j], -f[lim + j]), f[lim + j])
    accumulate_sample(f, ci[O_MET] + b * ci[WM], n, k, ci[K_FINAL], ci[K_AFTER], f[S_TOL],
                      f, ci[O_REF] + 2 * k * ci[WR], f, w + _wo(ci, W_Q), f, otc, f, otx, f, lim)
