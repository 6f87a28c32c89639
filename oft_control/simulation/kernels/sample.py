"""One controller stepped sample by sample with the compiled law, without a plant (the online
controller of `experiments.online`)."""

from __future__ import annotations

import numpy as np
from numba import njit

from .law import _control, _read_sensor, _wo
from .layout import (
    NZ,
    O_PAR,
    O_W,
    S_H,
    W_E,
    W_Q,
    W_QM,
    W_TC,
    W_TE,
    W_TF,
    W_TH,
    W_TX,
    W_Z,
    W_ZD,
    W_ZS,
    M,
    N,
    P,
)
from .steps import _finish_z


@njit(cache=True)
def _sample_step(ci, f, read, jj, gi, q_in, ob, oo) -> int:
    """One sample period of a lone controller (no plant; the online controller of
    `experiments.online`): the reading, τ_j and θ̂_j by `_control` at reference row gi,
    then z over the m RK4 substeps with reading and reference held — what `_step_start`,
    `_next_stage` and `_finish_z` do to z in the sampled-data loop, in the same order.

    read = 2: q_in is the plant's q, read through the sensor model (`_read_sensor`, sample
    jj); 1: q_in is the reading itself; 0: the previous reading is held. A q_in that is not
    finite or outside [f[ob:ob+n], f[ob+n:ob+2n]] is refused (held instead). From f[oo]:
    τ_j (n, unsaturated, N·m), θ̂_j (p), sat(τ_j) (n; zeros when z or τ is not finite),
    z_j (nz). Returns flags: 1 reading refused, 2 saturated, 4 not finite."""
    n, p, nz, m = ci[N], ci[P], ci[NZ], ci[M]
    w, par, h = ci[O_W], ci[O_PAR], f[S_H]
    lim = par + 4 * n + 2 * p + 2
    oz, ozs, ozd = w + _wo(ci, W_Z), w + _wo(ci, W_ZS), w + _wo(ci, W_ZD)
    otc, oqm, otx = w + _wo(ci, W_TC), w + _wo(ci, W_QM), w + _wo(ci, W_TX)
    oe, otf, ote, oth = w + _wo(ci, W_E), w + _wo(ci, W_TF), w + _wo(ci, W_TE), w + _wo(ci, W_TH)
    flags = 0
    if read:
        for j in range(n):
            if not (f[ob + j] <= q_in[j] <= f[ob + n + j]):    # NaN fails too
                flags = 1
                read = 0
    if read == 2:
        oq = w + _wo(ci, W_Q)
        for j in range(n):
            f[oq + j] = q_in[j]
        _read_sensor(ci, f, w, 0, jj)
    elif read == 1:
        for j in range(n):
            f[oqm + j] = q_in[j]
    ok = True
    for j in range(nz):
        f[oo + 2 * n + p + j] = f[oz + j]
    for k in range(m):
        for j in range(nz):
            f[ozs + j] = f[oz + j]
        if k == 0:
            _control(ci, f, par, gi, oqm, ozs, otc, ozd, oe, otf, ote, oth, True)
            for j in range(n):
                f[oo + j] = f[otc + j]
            for l in range(p):
                f[oo + n + l] = f[oth + l]
        else:
            _control(ci, f, par, gi, oqm, ozs, otx, ozd, oe, otf, ote, oth, False)
        for s in range(1, 4):
            c = h if s == 3 else 0.5 * h
            for j in range(nz):
                f[ozs + j] = f[oz + j] + c * f[ozd + (s - 1) * nz + j]
            _control(ci, f, par, gi, oqm, ozs, otx, ozd + s * nz, oe, otf, ote, oth, False)
        if not _finish_z(ci, f, w):
            ok = False
    for j in range(n):
        if not np.isfinite(f[oo + j]):
            ok = False
    for j in range(n):
        t = f[oo + j]
        if not ok:
            t = 0.0
        elif abs(t) > f[lim + j]:
            flags |= 2
        f[oo + n + p + j] = min(max(t, -f[lim + j]), f[lim + j])
    if not ok:
        flags |= 4
    return flags
