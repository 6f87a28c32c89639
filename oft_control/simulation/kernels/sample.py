"""One controller stepped sample by sample with the compiled law, without a plant (the online
controller of `experiments.online`)."""

from __future__ import annotations

import numpy as np
from numba import njit

from ...results.metrics import SETTLE_TOLERANCE_RAD
from .law import _control, _read_sensor
from .layout import (
    ADAPTIVE,
    CHUNK,
    CONFIG,
    HOLD_REF,
    LOG_EVERY,
    NZ,
    O_NOISE,
    O_PAR,
    O_REF,
    O_W,
    S_H,
    SCALARS,
    STEPS,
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
    WORK_OFFSETS,
    WP,
    WR,
    WW,
    B,
    D,
    M,
    N,
    P,
    _wo,
    member_parameters,
    work_offsets,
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


def sample_buffer(controller, limit, per_sample: int, h: float, qstep: float, delay: int,
                  rows: int, chunk: int = 1):
    """The int array `ci`, the float buffer `f` and views (``ref`` rows, ``work`` row,
    ``noise`` block, reading ``bounds``, tick output ``out``, their offsets ``o_bounds`` and
    ``o_out``) of one controller stepped sample by sample (`_sample_step`): the layout of
    `_buffer` with one member, `rows` held reference rows and no plant or log."""
    reg = controller.regressor
    n, nz, p = reg.num_joints, controller.state_size, reg.num_parameters
    adaptive = bool(controller.kernel_parameters()["adaptive"])
    par = member_parameters(controller, np.asarray(limit, float))
    wofs = work_offsets(n, nz, p, delay)
    ww, wr = int(wofs[-1]), n + (2 if adaptive else 1) * n * p
    sizes = [len(SCALARS), rows * wr, par.size, ww, chunk * n, 2 * n, 2 * n + p + nz]
    offs = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    f = np.zeros(int(offs[-1]))
    f[0:len(SCALARS)] = [h, np.inf, qstep, SETTLE_TOLERANCE_RAD]
    f[offs[2]:offs[3]] = par
    ci = np.zeros(len(CONFIG) + len(wofs), dtype=np.int64)
    ci[WORK_OFFSETS:] = wofs
    ci[[N, P, NZ, B, ADAPTIVE, M, D, LOG_EVERY, STEPS, CHUNK]] = [
        n, p, nz, 1, int(adaptive), per_sample, delay, 1, 0, chunk]
    ci[[O_REF, WR, O_PAR, WP, O_W, WW, O_NOISE]] = [offs[1], wr, offs[2], par.size, offs[3],
                                                    ww, offs[4]]
    ci[HOLD_REF] = 1
    views = {"ref": f[offs[1]:offs[2]].reshape(rows, wr), "work": f[offs[3]:offs[4]],
             "noise": f[offs[4]:offs[5]].reshape(chunk, n), "bounds": f[offs[5]:offs[6]],
             "out": f[offs[6]:offs[7]], "o_bounds": int(offs[5]), "o_out": int(offs[6]),
             "work_offsets": wofs, "adaptive": adaptive}
    return ci, f, views


def sample_step():
    """The compiled per-sample step `_sample_step`."""
    return _sample_step
