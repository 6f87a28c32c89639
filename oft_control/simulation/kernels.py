"""The compiled (numba) loop: the steps of `loop_numpy` for controllers that opt in.

A controller opts in through `Controller.kernel_parameters` (the OFT controllers: the law
τ = Y_d θ̂ + K_ϑ tanh ϑ + K_σ tanh σq̃ with θ̂ adaptive or fixed). One call of `_stage` does,
for every batch member, the RK4 bookkeeping of one stage and one evaluation of the law; the
plant between two calls stays Pinocchio (``pin.aba`` for one run, ``pin.abaInParallel`` for a
batch), with the plant's friction subtracted inside the kernel. Everything the kernel touches
lives in one flat float buffer and one int array (each array argument of a numba call costs
≈ 0.3 µs to unbox); the layout of both is defined once, here, in Python (`CONFIG`,
`WORK_ROW`), and the kernel reads its offsets from the int array.

The steps mirror `loop_numpy.NumpyLoop`: `_finish_step` (RK4 combination and divergence,
`NumpyLoop.rk4_step`/`accept`), `_read_sensor` (`measure`), `_control` (the law),
`_plant_input` (saturation and friction), `_accumulate` (`metrics.accumulate`), `_log_row`
(`record`). The arithmetic follows the numpy loop operation by operation; only the small
matrix–vector products sum in another order, so the two agree to rounding (≈ 1e-13 rad over
a 20 s run), and a batch member equals its single run bit for bit.
"""

from __future__ import annotations

import logging
import time

import numpy as np
import pinocchio as pin
from numba import njit

from ..errors import ConfigError
from ..model.friction import friction_torque_flat
from ..results.metrics import (AFTER, FINAL, LAST_ABOVE, PEAK_CMD, SAMPLES, SATURATED,
                               SETTLE_TOLERANCE_RAD, SUM_SQ)

if (LAST_ABOVE, SUM_SQ, FINAL, AFTER, SATURATED, SAMPLES, PEAK_CMD) != tuple(range(7)):
    # numba bakes these columns into its cached machine code and re-compiles only when this
    # file changes: a new metrics.STREAM_FIELDS layout must be written here too.
    raise RuntimeError("results.metrics.STREAM_FIELDS changed; update _accumulate and this "
                       "check in oft_control/simulation/kernels.py with it")
from .options import on_step_every
from .sensor import MeasurementNoise, SensorModel

log = logging.getLogger(__name__)

def unsupported(controllers, plant=None) -> str:
    """Why the kernel cannot run these controllers on this plant ('' when it can)."""
    bad = sorted({type(c).__name__ for c in controllers if c.kernel_parameters() is None})
    if bad:
        return f"the kernel implements the OFT law only (Controller.kernel_parameters), not {bad}"
    if plant is not None and plant.has_lag:
        return "the kernel has no actuator-lag state"
    if plant is not None and plant.friction is not None \
            and getattr(plant.friction, "to_flat", None) is None:
        return f"the kernel cannot evaluate the friction model {type(plant.friction).__name__}"
    return ""


# --- layout (defined once) -------------------------------------------------------------------

CONFIG = ("n", "p", "nz", "members", "adaptive", "per_sample", "delay", "log_every", "steps",
          "noise_chunk", "k_final", "k_after", "ref", "ref_width", "par", "par_width", "work",
          "work_width", "noise", "log", "log_width", "log_steps", "log_rows", "metrics",
          "metrics_width", "keep_log", "streaming", "plant_input", "hold_reference",
          "friction", "friction_par")
"""Slots of the int array `ci` (sizes, flags and offsets into the float buffer `f`)."""
(N, P, NZ, B, ADAPTIVE, M, D, LOG_EVERY, STEPS, CHUNK, K_FINAL, K_AFTER, O_REF, WR, O_PAR,
 WP, O_W, WW, O_NOISE, O_LOG, WL, O_LOGK, R, O_MET, WM, KEEP_LOG, STREAMING, O_PL, HOLD_REF,
 FRICTION, O_FRIC) = range(len(CONFIG))
SCALARS = ("h", "error_bound", "quantization_step", "settle_tolerance")
"""f[0:4]: RK4 step (s), error bound (rad), encoder resolution (rad), settling tolerance (rad)."""
S_H, S_BOUND, S_QSTEP, S_TOL = range(len(SCALARS))

WORK_ROW = (("q", "n"), ("v", "n"), ("z", "nz"), ("zs", "nz"), ("tc", "n"), ("a", "3n"),
            ("zd", "4nz"), ("qm", "n"), ("hist", "(d+1)n"), ("e", "n"), ("tf", "n"), ("te", "n"),
            ("th", "p"), ("tx", "n"), ("alive", "1"), ("last", "1"), ("nrow", "1"))
"""Columns of one member's work row: state q, v, z; stage z; τ_cmd; stage accelerations a₁…a₃;
stage ż₁…ż₄; held reading; delay line; law temporaries (q̃, tanh ϑ, tanh σq̃, θ̂, scratch τ);
alive flag, last step, log rows used."""
(W_Q, W_V, W_Z, W_ZS, W_TC, W_A, W_ZD, W_QM, W_HIST, W_E, W_TF, W_TE, W_TH, W_TX, W_ALIVE,
 W_LAST, W_NROW) = range(len(WORK_ROW))
W_WIDTH = len(WORK_ROW)
WORK_OFFSETS = len(CONFIG)
"""ci[WORK_OFFSETS + W_*] is the column of that work-row entry; ci[WORK_OFFSETS + W_WIDTH] the
row width."""
LOG_ROW = (("q", "n"), ("v", "n"), ("z", "nz"), ("tau_cmd", "n"), ("tau_applied", "n"),
           ("q_meas", "n"))
"""Columns of one log row (the `plan.RawRun` arrays)."""


def _size(rule: str, n: int, nz: int, p: int, d: int) -> int:
    """Entries of one `WORK_ROW`/`LOG_ROW` rule: "n", "nz", "p", "1", "3n", "4nz", "(d+1)n"."""
    unit = {"n": n, "nz": nz, "p": max(p, 1), "1": 1}
    if rule.startswith("(d+1)"):
        return (d + 1) * unit[rule[5:]]
    if rule[0].isdigit() and rule != "1":
        return int(rule[0]) * unit[rule[1:]]
    return unit[rule]


def work_offsets(n: int, nz: int, p: int, d: int) -> np.ndarray:
    """Column offsets of `WORK_ROW` for sizes n, nz, p and delay d, then the row width."""
    sizes = [_size(rule, n, nz, p, d) for _, rule in WORK_ROW]
    return np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)


def log_offsets(n: int, nz: int) -> np.ndarray:
    """Column offsets of `LOG_ROW`, then the row width."""
    sizes = [_size(rule, n, nz, 0, 0) for _, rule in LOG_ROW]
    return np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)



@njit(cache=True)
def _wo(ci, name):
    return ci[WORK_OFFSETS + name]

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
    plant friction's own compiled law (`friction.friction_torque_flat`)."""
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
def _accumulate(ci, f, w, b, k, lim):
    """`metrics.accumulate` of step k for member b (τ_cmd in the work row, τ_a its clip);
    the columns are those of `metrics.STREAM_FIELDS` (compile-time constants)."""
    n = ci[N]
    mt = ci[O_MET] + b * ci[WM]
    oq, otc = w + _wo(ci, W_Q), w + _wo(ci, W_TC)
    err = 0.0
    sq = 0.0
    sat = False
    for j in range(n):
        ej = f[ci[O_REF] + 2 * k * ci[WR] + j] - f[oq + j]
        sq += ej * ej
        if abs(ej) > err:
            err = abs(ej)
        tcj = abs(f[otc + j])
        if tcj > f[lim + j]:
            sat = True
        if tcj > f[mt + PEAK_CMD + j]:
            f[mt + PEAK_CMD + j] = tcj
        taj = abs(min(max(f[otc + j], -f[lim + j]), f[lim + j]))
        if taj > f[mt + PEAK_CMD + n + j]:
            f[mt + PEAK_CMD + n + j] = taj
    if err >= f[S_TOL]:
        f[mt + LAST_ABOVE] = k
    f[mt + SUM_SQ] += sq
    if k >= ci[K_FINAL] and err > f[mt + FINAL]:
        f[mt + FINAL] = err
    if k >= ci[K_AFTER] and err > f[mt + AFTER]:
        f[mt + AFTER] = err
    if sat:
        f[mt + SATURATED] += 1
    f[mt + SAMPLES] += 1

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
    par = _member_parameters(controller, np.asarray(limit, float))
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


def _buffer(plan, controllers, plant, raw, keep_log, streaming, noise_block):
    """The int array `ci` and the float buffer `f` of a run, and views into `f`."""
    c0 = controllers[0]
    nb, n, nz = len(controllers), plan.n, plan.nz
    reg = c0.regressor
    p = reg.num_parameters
    d, m = plan.delay, plan.per_sample
    ref, G = plan.ref, len(plan.grid)
    adaptive = ref.regressor_rate is not None and c0.kernel_parameters()["adaptive"]
    y = ref.regressor if ref.regressor is not None else reg.matrix(ref.q, ref.qd, ref.qdd)
    blocks = [ref.q, y.reshape(G, n * p)]
    if adaptive:
        blocks.append(ref.regressor_rate.reshape(G, n * p))
    ref_width = sum(b.shape[1] for b in blocks)
    par = np.stack([_member_parameters(c, plan.limit) for c in controllers])
    wofs = work_offsets(n, nz, p, d)
    ww = int(wofs[-1])
    chunk = max(1, min(noise_block, plan.steps // max(m, 1) + 1)) if m else 1
    rows_n = raw.q.shape[0] if keep_log else 1
    wl = int(log_offsets(n, nz)[-1])
    wm = raw.stream.shape[1]
    fric = (np.zeros(0) if plant is None or plant.friction is None
            else np.asarray(plant.friction.to_flat(), float))
    sizes = [len(SCALARS), G * ref_width, par.size, nb * ww, chunk * nb * n, rows_n * nb * wl,
             rows_n * nb, nb * wm, 3 * nb * n, fric.size]
    offs = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    f = np.zeros(int(offs[-1]))
    f[0:len(SCALARS)] = [plan.h, plan.error_bound, plan.qstep, SETTLE_TOLERANCE_RAD]
    # the reference table (q_d, Y_d, Ẏ_d per grid point) written into f directly: one copy
    np.concatenate(blocks, axis=1, out=f[offs[1]:offs[2]].reshape(G, ref_width))
    f[offs[2]:offs[3]] = par.ravel()
    f[offs[9]:offs[10]] = fric
    ci = np.zeros(len(CONFIG) + len(wofs), dtype=np.int64)
    ci[WORK_OFFSETS:] = wofs
    ci[[N, P, NZ, B, ADAPTIVE, M, D, LOG_EVERY, STEPS, CHUNK, K_FINAL, K_AFTER]] = [
        n, p, nz, nb, int(adaptive), m, d, plan.log_every, plan.steps, chunk,
        plan.final_window_start, plan.after5_start]
    ci[[O_REF, WR, O_PAR, WP, O_W, WW, O_NOISE, O_LOG, WL, O_LOGK, R, O_MET, WM]] = [
        offs[1], ref_width, offs[2], par.shape[1], offs[3], ww, offs[4], offs[5], wl,
        offs[6], rows_n, offs[7], wm]
    ci[KEEP_LOG], ci[STREAMING], ci[O_PL] = int(keep_log), int(streaming), offs[8]
    ci[HOLD_REF], ci[FRICTION], ci[O_FRIC] = int(plan.hold_reference), int(fric.size > 0), offs[9]
    views = {"work": f[offs[3]:offs[4]].reshape(nb, ww),
             "noise": f[offs[4]:offs[5]].reshape(chunk, nb, n),
             "log": f[offs[5]:offs[6]].reshape(rows_n, nb, wl),
             "log_steps": f[offs[6]:offs[7]].reshape(rows_n, nb),
             "metrics": f[offs[7]:offs[8]].reshape(nb, wm),
             "plant": f[offs[8]:offs[9]].reshape(3, nb, n), "work_offsets": wofs,
             "chunk": chunk}
    return ci, f, views


def _member_parameters(controller, limit: np.ndarray) -> np.ndarray:
    """The controller's `kernel_parameters` vector followed by τ_max (the kernel's layout)."""
    return np.concatenate([controller.kernel_parameters()["vector"], limit]).astype(float)


def integrate(plan, controllers, plant, q, v, z, seeds, raw, threads: int = 1,
              keep_log: bool = True, streaming: bool = False, noise_block: int = 1024,
              on_step=None):
    """Run the loop of `loop_numpy.NumpyLoop` with the compiled kernel (`on_step(t, q)`:
    see `simulation.simulate`; one member only).

    One member uses ``pin.aba``; several use ``pin.abaInParallel(threads, ModelPool)``.
    Fills and returns `raw` (log rows, statuses, metric accumulators, wall time).
    """
    nb, n, nz = len(controllers), plan.n, plan.nz
    ci, f, view = _buffer(plan, controllers, plant, raw, keep_log, streaming, noise_block)
    chunk = view["chunk"]
    _initial_state(view, plan, raw, q, v, z)
    noise = _noise(plan, seeds, chunk) if plan.per_sample else None
    raw.wall_time_s = _loop(plan, ci, f, view, plant.robot, nb, threads, noise, chunk, on_step)
    raw.backend = "numba"
    _unpack(raw, view, keep_log, n, nz)
    return raw


def _initial_state(view, plan, raw, q, v, z) -> None:
    """Reset the log and accumulators and write the members' initial (q, v, z) into the
    work rows (q, v, z of shape (B, n), (B, n), (B, nz))."""
    W, wofs, n, nz = view["work"], view["work_offsets"], plan.n, plan.nz
    view["log"][:] = np.nan
    view["log_steps"][:] = -1
    view["metrics"][:] = raw.stream
    W[:, wofs[W_Q]:wofs[W_Q] + n] = q
    W[:, wofs[W_V]:wofs[W_V] + n] = v
    W[:, wofs[W_Z]:wofs[W_Z] + nz] = z
    W[:, wofs[W_ALIVE]] = 1.0
    W[:, wofs[W_LAST]] = plan.steps


def _noise(plan, seeds, chunk: int):
    """The members' seeded measurement noise drawn `chunk` samples at a time, or None."""
    if plan.noise_std <= 0:
        return None
    return MeasurementNoise(SensorModel(sample_rate_hz=1.0, noise_std_rad=plan.noise_std),
                            plan.n, seeds=seeds, block=chunk)


def _loop(plan, ci, f, view, robot, nb, threads, noise, chunk, on_step=None) -> float:
    """The time loop: one kernel call and one ABA call per RK4 stage; returns its wall time."""
    qs, vs, ta = view["plant"]
    m, steps = plan.per_sample, plan.steps
    if nb == 1:
        model, data, aba, world = robot.model, robot.data, pin.aba, pin.Convention.WORLD
        q1, v1, t1 = qs[0], vs[0], ta[0]
    else:
        pool = pin.ModelPool(robot.model, max(threads, 1))
        acc = np.zeros((nb, plan.n))
        a_flat = acc.reshape(-1)
        qsT, vsT, taT, accT = qs.T, vs.T, ta.T, acc.T
        par_aba = pin.abaInParallel
    stage = _stage
    every, h = on_step_every(plan.h), plan.h
    if on_step is not None and nb != 1:
        raise ConfigError("on_step observes one run, not a batch")
    a = np.zeros(nb * plan.n)
    start = time.perf_counter()
    with np.errstate(all="ignore"):
        for k in range(steps + 1):
            if noise is not None and k % m == 0 and (k // m) % chunk == 0:
                noise.refill()              # in order: block k // m of every member
                view["noise"][:] = noise.values
            alive = stage(k, 0, ci, f, a) != 0
            if on_step is not None and alive and k % every == 0:
                on_step(k * h, q1)          # the plant's q at the start of step k
            if not alive or k == steps:
                break
            if nb == 1:                     # unrolled: this loop is the whole cost of a run
                stage(k, 1, ci, f, aba(model, data, q1, v1, t1, world))
                stage(k, 2, ci, f, aba(model, data, q1, v1, t1, world))
                stage(k, 3, ci, f, aba(model, data, q1, v1, t1, world))
                a = aba(model, data, q1, v1, t1, world)
            else:
                for s in (1, 2, 3):
                    par_aba(threads, pool, qsT, vsT, taT, accT)
                    stage(k, s, ci, f, a_flat)
                par_aba(threads, pool, qsT, vsT, taT, accT)
                a = a_flat
    return time.perf_counter() - start


def _unpack(raw, view, keep_log: bool, n: int, nz: int) -> None:
    """Copy the kernel's log, statuses and accumulators into the `RawRun`."""
    W, wofs = view["work"], view["work_offsets"]
    if keep_log:
        log_rows, lo = view["log"], log_offsets(n, nz)
        for k, (name, _) in enumerate(LOG_ROW):
            getattr(raw, name)[:] = log_rows[:, :, lo[k]:lo[k + 1]]
        raw.log_step[:] = view["log_steps"].astype(np.int64)
    raw.rows[:] = W[:, wofs[W_NROW]].astype(np.int64)
    raw.status[:] = (W[:, wofs[W_ALIVE]] == 0.0).astype(np.int64)
    raw.last_step[:] = W[:, wofs[W_LAST]].astype(np.int64)
    raw.stream[:] = view["metrics"]


def integrate_external(plan, controller, engine, q, v, z, seed, raw, noise_block: int = 1024,
                       on_step=None):
    """The sampled-data loop of one member with the compiled law and another engine's plant
    step (``engine.reset(q, v)``, ``engine.step(τ)``, ``engine.state() -> (q, v)``, e.g. the
    MuJoCo plant): per step one kernel call per RK4 stage of z and one engine step with
    sat(τ_j) held. Fills and returns `raw` like `integrate`."""
    n, nz, m = plan.n, plan.nz, plan.per_sample
    if m < 1:
        raise ConfigError("the external-engine loop needs a sampled-data plan")
    ci, f, view = _buffer(plan, [controller], None, raw, True, False, noise_block)
    chunk = view["chunk"]
    _initial_state(view, plan, raw, q[:1], v[:1], z[:1])
    noise = _noise(plan, [seed], chunk)
    tau = view["plant"][2][0]
    zero = np.zeros(n)
    engine.reset(q[0], v[0])
    q_now, v_now = np.array(q[0], float), np.array(v[0], float)
    stage, step, state = _stage_external, engine.step, engine.state
    every = on_step_every(plan.h)
    start = time.perf_counter()
    with np.errstate(all="ignore"):
        for k in range(plan.steps + 1):
            if noise is not None and k % m == 0 and (k // m) % chunk == 0:
                noise.refill()              # in order: block k // m of every member
                view["noise"][:] = noise.values
            if k > 0:
                q_now, v_now = state()
            alive = stage(k, 0, ci, f, q_now, v_now, zero) != 0
            if on_step is not None and alive and k % every == 0:
                on_step(k * plan.h, q_now)
            if not alive or k == plan.steps:
                break
            stage(k, 1, ci, f, q_now, v_now, zero)
            stage(k, 2, ci, f, q_now, v_now, zero)
            stage(k, 3, ci, f, q_now, v_now, zero)
            step(tau)
    raw.wall_time_s = time.perf_counter() - start
    raw.backend = "numba"
    _unpack(raw, view, True, n, nz)
    return raw
