"""The controller side of one member in the compiled loop: the sensor reading, the OFT law
and the plant input (saturation and the plant's friction)."""

from __future__ import annotations

import numpy as np
from numba import njit

from ...model.friction_law import friction_torque_flat
from .layout import (
    ADAPTIVE,
    CHUNK,
    FRICTION,
    O_FRIC,
    O_NOISE,
    O_REF,
    S_QSTEP,
    W_HIST,
    W_Q,
    W_QM,
    WORK_OFFSETS,
    WR,
    B,
    D,
    N,
    P,
)


@njit(cache=True)
def _wo(ci, name):
    """The column of work-row entry `name` (a `layout.W_*`) in a member's work row."""
    return ci[WORK_OFFSETS + name]


@njit(cache=True)
def _read_sensor(ci, f, w, b, jj):
    """Reading of sample jj into the held q_meas: Q(q) + n_jj through the delay line."""
    n, d = ci[N], ci[D]
    qstep = f[S_QSTEP]
    oq, oqm, ohist = w + _wo(ci, W_Q), w + _wo(ci, W_QM), w + _wo(ci, W_HIST)
    slot = jj % (d + 1)
    noise = ci[O_NOISE] + ((jj % ci[CHUNK]) * ci[B] + b) * n
    for j in range(n):
        y = f[oq + j]
        if qstep > 0.0:
            y = np.round(y / qstep) * qstep
        f[ohist + slot * n + j] = y + f[noise + j]
    use = (jj - d) % (d + 1) if jj >= d else 0
    for j in range(n):
        f[oqm + j] = f[ohist + use * n + j]


@njit(cache=True)
def _control(ci, f, par, gi, o_qm, o_z, o_tau, o_zd, o_e, o_tf, o_te, o_th, need_tau):
    """ż (at f[o_zd:]) of one member at grid index gi, and τ (at f[o_tau:]) when
    `need_tau` (a sampled-data stage holds τ and needs ż only).

    One pass over the rows of Y_d and Ẏ_d (row-major n × p, read contiguously) forms
    Yᵀq̃ for θ̂ and ż_θ = −Ẏ_dᵀq̃ − ξ Y_dᵀ(tanh ϑ − tanh σq̃) together."""
    n, p = ci[N], ci[P]
    rr = ci[O_REF] + gi * ci[WR]
    oy = rr + n
    oyd = oy + n * p
    # par: kth(n) ksig(n) sigma A(n) Bf(n) gamma(p) xi theta_model(p) limit(n)
    kth, ksig, sig = par, par + n, par + 2 * n
    pa, pb = sig + 1, sig + 1 + n
    gam = pb + n
    xi = gam + p
    thm = xi + 1
    sigma = f[sig]
    for j in range(n):
        e = f[rr + j] - f[o_qm + j]
        f[o_e + j] = e
        tf = np.tanh(f[o_z + j] + f[pb + j] * e)
        te = np.tanh(sigma * e)
        f[o_tf + j] = tf
        f[o_te + j] = te
        f[o_zd + j] = -f[pa + j] * tf
    if ci[ADAPTIVE]:
        x = f[xi]
        ozt = o_zd + n
        for l in range(p):
            f[o_th + l] = 0.0
            f[ozt + l] = 0.0
        for j in range(n):
            ej = f[o_e + j]
            dj = x * (f[o_tf + j] - f[o_te + j])
            ry, ryd = oy + j * p, oyd + j * p
            for l in range(p):
                y = f[ry + l]
                f[o_th + l] += y * ej
                f[ozt + l] -= f[ryd + l] * ej + y * dj
        if not need_tau:
            return
        for l in range(p):
            f[o_th + l] = f[gam + l] * (f[o_th + l] + f[o_z + n + l])
    elif not need_tau:
        return
    else:
        for l in range(p):
            f[o_th + l] = f[thm + l]
    for j in range(n):
        acc = 0.0
        ry = oy + j * p
        for l in range(p):
            acc += f[ry + l] * f[o_th + l]
        f[o_tau + j] = acc + (f[kth + j] * f[o_tf + j] + f[ksig + j] * f[o_te + j])

@njit(cache=True)
def _plant_input(ci, f, o_tau, pvs, pta, lim):
    """τ_a = sat(τ) − τ_f(v_stage) into the plant's torque input (one member); τ_f is the
    plant friction's own compiled law (`friction_law.friction_torque_flat`)."""
    n = ci[N]
    if ci[FRICTION]:
        friction_torque_flat(f, ci[O_FRIC], n, f, pvs, f, pta)
        for j in range(n):
            t = f[o_tau + j]
            f[pta + j] = min(max(t, -f[lim + j]), f[lim + j]) - f[pta + j]
    else:
        for j in range(n):
            t = f[o_tau + j]
            f[pta + j] = min(max(t, -f[lim + j]), f[lim + j])
