"""The compiled RK4 stages with hold: one call of `_stage` per stage for every member (the
Pinocchio loop), `_stage_external` for one member whose plant another engine steps and
`_step_external`, its four stages of one step in one call."""

from __future__ import annotations

import numpy as np
from numba import njit

from .law import _control, _plant_input, _read_sensor, _wo
from .layout import (
    FRICTION,
    HOLD_REF,
    KEEP_LOG,
    LOG_EVERY,
    NZ,
    O_PAR,
    O_PL,
    O_REF,
    O_W,
    S_BOUND,
    S_H,
    STEPS,
    STREAMING,
    W_A,
    W_ALIVE,
    W_E,
    W_LAST,
    W_Q,
    W_QM,
    W_TC,
    W_TE,
    W_TF,
    W_TH,
    W_TX,
    W_V,
    W_Z,
    W_ZD,
    W_ZS,
    WP,
    WR,
    WW,
    B,
    M,
    N,
    P,
)
from .observe import _accumulate, _log_row


@njit(cache=True)
def _finish_z(ci, f, w) -> bool:
    """z ← z + h/6 (ż₁ + 2ż₂ + 2ż₃ + ż₄) from the stored stage derivatives; False if not
    finite."""
    nz, h = ci[NZ], f[S_H]
    oz, ozd = w + _wo(ci, W_Z), w + _wo(ci, W_ZD)
    ok = True
    for j in range(nz):
        zn = f[oz + j] + (h / 6) * (f[ozd + j] + 2 * f[ozd + nz + j]
                                    + 2 * f[ozd + 2 * nz + j] + f[ozd + 3 * nz + j])
        f[oz + j] = zn
        if not np.isfinite(zn):
            ok = False
    return ok

@njit(cache=True)
def _within_bound(ci, f, w, k) -> bool:
    """max_j |q_d,j(t_k) − q_j| ≤ the error bound and v finite (the divergence check)."""
    oq, ov = w + _wo(ci, W_Q), w + _wo(ci, W_V)
    ok = True
    err = 0.0
    for j in range(ci[N]):
        ej = abs(f[ci[O_REF] + 2 * k * ci[WR] + j] - f[oq + j])
        if not ej <= err:
            err = ej if not np.isnan(ej) else np.inf
        if not np.isfinite(f[ov + j]):
            ok = False
    return ok and err <= f[S_BOUND]

@njit(cache=True)
def _finish_step(ci, f, w, b, k, a_in) -> bool:
    """Finish step k − 1 of member b with a₄ = a_in: RK4 combination; False if diverged."""
    n, h = ci[N], f[S_H]
    oq, ov, oa = w + _wo(ci, W_Q), w + _wo(ci, W_V), w + _wo(ci, W_A)
    for j in range(n):
        v1 = f[ov + j]
        a1, a2, a3 = f[oa + j], f[oa + n + j], f[oa + 2 * n + j]
        a4 = a_in[b * n + j]
        v2 = v1 + 0.5 * h * a1         # v2, v3, v4 recomputed exactly as they were formed
        v3 = v1 + 0.5 * h * a2
        v4 = v1 + h * a3
        f[oq + j] = f[oq + j] + (h / 6) * (v1 + 2 * v2 + 2 * v3 + v4)
        f[ov + j] = v1 + (h / 6) * (a1 + 2 * a2 + 2 * a3 + a4)
    z_ok = _finish_z(ci, f, w)
    return _within_bound(ci, f, w, k) and z_ok


@njit(cache=True)
def _step_start(ci, f, w, b, k, par, pqs, pvs, pta, lim):
    """Stage 0 of step k (state at t_k): sensor, law, plant input, metrics, log."""
    n, nz, m = ci[N], ci[NZ], ci[M]
    oq, ov, oz, ozs = w + _wo(ci, W_Q), w + _wo(ci, W_V), w + _wo(ci, W_Z), w + _wo(ci, W_ZS)
    otc, ozd, oqm = w + _wo(ci, W_TC), w + _wo(ci, W_ZD), w + _wo(ci, W_QM)
    oe, otf, ote, oth = w + _wo(ci, W_E), w + _wo(ci, W_TF), w + _wo(ci, W_TE), w + _wo(ci, W_TH)
    for j in range(n):
        f[pqs + j] = f[oq + j]
        f[pvs + j] = f[ov + j]
    for j in range(nz):
        f[ozs + j] = f[oz + j]
    gi = 2 * (k - k % m) if m and ci[HOLD_REF] else 2 * k
    if m and k % m == 0:
        _read_sensor(ci, f, w, b, k // m)
        _control(ci, f, par, gi, oqm, ozs, otc, ozd, oe, otf, ote, oth, True)
        _plant_input(ci, f, otc, pvs, pta, lim)
    elif m:
        _control(ci, f, par, gi, oqm, ozs, w + _wo(ci, W_TX), ozd, oe, otf, ote, oth, False)
        if ci[FRICTION]:                       # held τ, friction of the new velocity
            _plant_input(ci, f, otc, pvs, pta, lim)
    else:
        _control(ci, f, par, gi, pqs, ozs, otc, ozd, oe, otf, ote, oth, True)
        _plant_input(ci, f, otc, pvs, pta, lim)
    if ci[STREAMING]:
        _accumulate(ci, f, w, b, k, lim)
    if ci[KEEP_LOG] and (k % ci[LOG_EVERY] == 0 or k == ci[STEPS]):
        _log_row(ci, f, w, b, k, otc, lim, oqm if m else oq, False)

@njit(cache=True)
def _next_stage(ci, f, w, b, k, s, par, pqs, pvs, pta, lim, a_in):
    """Stage s = 1…3 of step k: store a_s, form the stage-(s+1) state, evaluate the law."""
    n, nz, m = ci[N], ci[NZ], ci[M]
    h = f[S_H]
    oq, ov, oz, ozs = w + _wo(ci, W_Q), w + _wo(ci, W_V), w + _wo(ci, W_Z), w + _wo(ci, W_ZS)
    oa, ozd = w + _wo(ci, W_A), w + _wo(ci, W_ZD)
    oe, otf, ote, oth = w + _wo(ci, W_E), w + _wo(ci, W_TF), w + _wo(ci, W_TE), w + _wo(ci, W_TH)
    for j in range(n):
        f[oa + (s - 1) * n + j] = a_in[b * n + j]
    c = h if s == 3 else 0.5 * h
    for j in range(n):                 # v_s is the stage-s velocity still in the input
        vsj = f[pvs + j]
        f[pqs + j] = f[oq + j] + c * vsj
        f[pvs + j] = f[ov + j] + c * a_in[b * n + j]
    for j in range(nz):
        f[ozs + j] = f[oz + j] + c * f[ozd + (s - 1) * nz + j]
    gi = 2 * k + (2 if s == 3 else 1)
    if m and ci[HOLD_REF]:
        gi = 2 * (k - k % m)
    if m:
        _control(ci, f, par, gi, w + _wo(ci, W_QM), ozs, w + _wo(ci, W_TX), ozd + s * nz,
                 oe, otf, ote, oth, False)
        if ci[FRICTION]:
            _plant_input(ci, f, w + _wo(ci, W_TC), pvs, pta, lim)
    else:
        # τ_cmd of the step start stays in W_TC for the log; stages use the scratch W_TX
        _control(ci, f, par, gi, pqs, ozs, w + _wo(ci, W_TX), ozd + s * nz, oe, otf, ote, oth,
                 True)
        _plant_input(ci, f, w + _wo(ci, W_TX), pvs, pta, lim)

@njit(cache=True)
def _stage(k, s, ci, f, a_in):
    """Stage s (0…3) of step k for every member; returns the number of live members.

    s = 0 first finishes step k − 1 with a_in = a₄ (when k > 0), checks divergence, then
    evaluates the step-start stage; s = 1…3 store a_s = a_in and evaluate stage s + 1.
    Afterwards the plant input (q, v, τ_a of every member) holds the next ABA's arguments.
    """
    n, nb = ci[N], ci[B]
    live = 0
    for b in range(nb):
        w = ci[O_W] + b * ci[WW]
        if f[w + _wo(ci, W_ALIVE)] == 0.0:
            continue
        par = ci[O_PAR] + b * ci[WP]
        lim = par + 4 * n + 2 * ci[P] + 2
        pqs = ci[O_PL] + b * n             # plant input: q, v, τ_a of every member
        pvs = pqs + nb * n
        pta = pvs + nb * n
        if s == 0:
            if k > 0 and not _finish_step(ci, f, w, b, k, a_in):
                f[w + _wo(ci, W_ALIVE)] = 0.0
                f[w + _wo(ci, W_LAST)] = k
                if ci[KEEP_LOG]:
                    qm = w + _wo(ci, W_QM if ci[M] else W_Q)
                    _log_row(ci, f, w, b, k, pta, lim, qm, True)
                continue
            _step_start(ci, f, w, b, k, par, pqs, pvs, pta, lim)
        else:
            _next_stage(ci, f, w, b, k, s, par, pqs, pvs, pta, lim, a_in)
        live += 1
    return live


@njit(cache=True)
def _set_external_state(ci, f, w, k, q_new, v_new) -> bool:
    """Finish step k − 1 when another engine integrated the plant: its (q, v), z by the RK4
    combination of the stored stage derivatives; False if diverged (as `_finish_step`)."""
    oq, ov = w + _wo(ci, W_Q), w + _wo(ci, W_V)
    for j in range(ci[N]):
        f[oq + j] = q_new[j]
        f[ov + j] = v_new[j]
    z_ok = _finish_z(ci, f, w)
    return _within_bound(ci, f, w, k) and z_ok


@njit(cache=True)
def _stage_external(k, s, ci, f, q_new, v_new, a_zero):
    """`_stage` of one member whose plant another engine integrates (MuJoCo): at s = 0 its
    state after step k − 1 is (q_new, v_new); stages 1…3 integrate z with the inputs held
    (sampled-data mode). Returns 1 while the member is alive, else 0."""
    n = ci[N]
    w = ci[O_W]
    if f[w + _wo(ci, W_ALIVE)] == 0.0:
        return 0
    par = ci[O_PAR]
    lim = par + 4 * n + 2 * ci[P] + 2
    pqs = ci[O_PL]
    pvs = pqs + n
    pta = pvs + n
    if s == 0:
        if k > 0 and not _set_external_state(ci, f, w, k, q_new, v_new):
            f[w + _wo(ci, W_ALIVE)] = 0.0
            f[w + _wo(ci, W_LAST)] = k
            if ci[KEEP_LOG]:
                _log_row(ci, f, w, 0, k, pta, lim, w + _wo(ci, W_QM), True)
            return 0
        _step_start(ci, f, w, 0, k, par, pqs, pvs, pta, lim)
    else:
        _next_stage(ci, f, w, 0, k, s, par, pqs, pvs, pta, lim, a_zero)
    return 1


@njit(cache=True)
def _step_external(k, ci, f, q_new, v_new, a_zero):
    """The four stages of step k of `_stage_external` in one call (between two steps of the
    other engine the stages need nothing from it): stage 0 with the engine's state (q_new,
    v_new) after step k − 1, then, while alive and k is not the last step, stages 1…3.
    Returns 1 while the member is alive, else 0."""
    alive = _stage_external(k, 0, ci, f, q_new, v_new, a_zero)
    if alive == 0 or k == ci[STEPS]:
        return alive
    for s in range(1, 4):
        _stage_external(k, s, ci, f, q_new, v_new, a_zero)
    return alive
