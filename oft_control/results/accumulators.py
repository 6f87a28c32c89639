"""The per-sample arithmetic of the summary metrics, written once and compiled (numba).

Both integration loops add each step to a member's accumulator row with `accumulate_sample`:
the compiled loop on its one flat buffer (`simulation.kernels.observe`), the numpy loop
through `accumulate` for its (B, n) arrays — as both evaluate the plant's friction with
`model.friction_law.friction_torque_flat`. The columns of the row are those of
`metrics.STREAM_FIELDS` (compile-time constants here: `results/metrics.py` is one of the
`_compiled_cache.COMPILED_SOURCES`, so editing it re-compiles this file's cached code).
`metrics.accumulate_series` computes the same row from whole saved series (vectorised over
time; a test holds the two together).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .._compiled_cache import ensure_fresh
from .metrics import (
    AFTER,
    FINAL,
    LAST_ABOVE,
    PEAK_CMD,
    SAMPLES,
    SATURATED,
    SETTLE_TOLERANCE_RAD,
    SUM_SQ,
)

ensure_fresh()   # numba's cache of this file: today's metrics layout


@njit(cache=True)
def accumulate_sample(acc, o_acc, n, k, k_final, k_after, tol, ref, o_ref, q, o_q, tc, o_tc,
                      ta, o_ta, lim, o_lim):  # pragma: no cover - compiled
    """Add sample k of one member to its accumulator row acc[o_acc : o_acc + 6 + 2n].

    n joints; tracking error q̃_j = ref[o_ref + j] − q[o_q + j] (rad); τ_cmd at tc[o_tc:],
    τ_applied at ta[o_ta:], τ_max at lim[o_lim:] (N·m); k_final, k_after: the first steps of
    the final window and of t ≥ `metrics.AFTER_S`; tol: the settling tolerance (rad). The
    arrays may be one buffer (the compiled loop's layout). Per figure: the last step with
    max_j |q̃_j| ≥ tol, Σ q̃², max |q̃| in the final window and after AFTER_S, the count of
    samples with any |τ_cmd,j| > τ_max,j, the sample count, peak |τ_cmd,j| and |τ_applied,j|.
    """
    err = 0.0
    sq = 0.0
    sat = False
    for j in range(n):
        ej = ref[o_ref + j] - q[o_q + j]
        sq += ej * ej
        if abs(ej) > err:
            err = abs(ej)
        tcj = abs(tc[o_tc + j])
        if tcj > lim[o_lim + j]:
            sat = True
        peak = o_acc + PEAK_CMD + j
        if tcj > acc[peak]:
            acc[peak] = tcj
        taj = abs(ta[o_ta + j])
        if taj > acc[peak + n]:
            acc[peak + n] = taj
    if err >= tol:
        acc[o_acc + LAST_ABOVE] = k
    acc[o_acc + SUM_SQ] += sq
    if k >= k_final and err > acc[o_acc + FINAL]:
        acc[o_acc + FINAL] = err
    if k >= k_after and err > acc[o_acc + AFTER]:
        acc[o_acc + AFTER] = err
    if sat:
        acc[o_acc + SATURATED] += 1
    acc[o_acc + SAMPLES] += 1


@njit(cache=True)
def _accumulate_rows(acc, k, ref, q, tc, ta, lim, k_final, k_after, tol):  # pragma: no cover
    """`accumulate_sample` for every row b of q, tc, ta (B, n) into acc[b]."""
    n = q.shape[1]
    for b in range(q.shape[0]):
        accumulate_sample(acc[b], 0, n, k, k_final, k_after, tol, ref, 0, q[b], 0, tc[b], 0,
                          ta[b], 0, lim, 0)


def accumulate(acc: np.ndarray, k: int, ref: np.ndarray, q: np.ndarray, tau_cmd: np.ndarray,
               tau_applied: np.ndarray, limit: np.ndarray, k_final: int, k_after: int) -> None:
    """Add sample k of B members to their accumulator rows `acc` (B, 6 + 2n), in place.

    ref: q_d(t_k) (n,), rad; q, tau_cmd, tau_applied: (B, n) (rad, N·m); limit: τ_max (n,),
    N·m; k_final, k_after as in `accumulate_sample`.
    """
    if not (acc.flags.c_contiguous and acc.dtype == np.float64):
        raise ValueError("accumulate: the accumulator rows must be a C-contiguous float64 "
                         "array (they are updated in place)")
    q, tau_cmd, tau_applied, ref, limit = (np.ascontiguousarray(x, dtype=np.float64) for x in
                                           (q, tau_cmd, tau_applied, ref, limit))
    _accumulate_rows(acc, int(k), ref, q, tau_cmd, tau_applied, limit, int(k_final),
                     int(k_after), SETTLE_TOLERANCE_RAD)
