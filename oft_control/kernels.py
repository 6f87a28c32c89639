"""The compiled (numba) backend of the simulator for the OFT controllers.

One call of `_stage` does, for every batch member, the RK4 bookkeeping of one stage and one
evaluation of the controller (`AdaptiveOFT` or `FixedModelOFT`, same equations as their
``evaluate``); the plant between two calls stays Pinocchio (``pin.aba`` for one run,
``pin.abaInParallel`` for a batch). Everything the kernel touches lives in one flat float
buffer and one int array (each array argument of a numba call costs ≈ 0.3 µs to unbox), so a
stage costs one kernel call plus one ABA call from Python.

The arithmetic follows `simulation.integrate_numpy` operation by operation; only the small
matrix–vector products sum in another order, so the two backends agree to rounding (≈ 1e-13
rad over a 20 s run), and a batch member equals its single run bit for bit.
numba is optional: without it `available()` is False and the simulator uses numpy.
"""

from __future__ import annotations

import logging
import time

import numpy as np
import pinocchio as pin

from .controllers.adaptive_oft import AdaptiveOFT, FixedModelOFT
from .results import SETTLE_TOLERANCE_RAD
from .sensing import MeasurementNoise, SensorModel

log = logging.getLogger(__name__)

SUPPORTED = ("AdaptiveOFT", "FixedModelOFT")
"""Controller classes the kernel implements (exact classes, not subclasses)."""

try:  # pragma: no cover - exercised when numba is missing
    import numba
    _HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    numba = None
    _HAVE_NUMBA = False


def available() -> bool:
    """True when numba can be imported."""
    return _HAVE_NUMBA


def supports(controller) -> bool:
    """True for the exact classes `AdaptiveOFT` and `FixedModelOFT`."""
    return type(controller) in (AdaptiveOFT, FixedModelOFT)


# --- layout ------------------------------------------------------------------------------

# int config ci[...]
(N, P, NZ, B, ADAPTIVE, M, D, LOG_EVERY, STEPS, CHUNK, K_FINAL, K_AFTER5, O_REF, WR, O_PAR,
 WP, O_W, WW, O_NOISE, O_LOG, WL, O_LOGK, R, O_MET, WM, KEEP_LOG, STREAMING, O_PL, HOLD_REF,
 NCI) = range(30)
# scalars f[0:4]
S_H, S_BOUND, S_QSTEP, S_TOL = range(4)


def _offsets_w(n: int, nz: int, p: int, d: int) -> dict:
    """Column offsets inside one member's work row."""
    names = [("q", n), ("v", n), ("z", nz), ("zs", nz), ("tc", n), ("a", 3 * n), ("zd", 4 * nz), ("qm", n), ("hist", (d + 1) * n),
             ("e", n), ("tf", n), ("te", n), ("th", max(p, 1)), ("tx", n), ("alive", 1), ("last", 1),
             ("nrow", 1)]
    out, k = {}, 0
    for name, size in names:
        out[name] = k
        k += size
    out["width"] = k
    return out


if _HAVE_NUMBA:
    from numba import njit

    @njit(cache=True)
    def _wofs(n, nz, p, d):
        q = 0
        v = q + n
        z = v + n
        zs = z + nz
        tc = zs + nz
        a = tc + n
        zd = a + 3 * n
        qm = zd + 4 * nz
        hist = qm + n
        e = hist + (d + 1) * n
        tf = e + n
        te = tf + n
        th = te + n
        tx = th + max(p, 1)
        alive = tx + n
        last = alive + 1
        nrow = last + 1
        return q, v, z, zs, tc, a, zd, qm, hist, e, tf, te, th, tx, alive, last, nrow

    @njit(cache=True)
    def _control(ci, f, w, par, gi, o_qm, o_z, o_tau, o_zd, o_e, o_tf, o_te, o_th):
        """τ (at f[o_tau:]) and ż (at f[o_zd:]) of one member at grid index gi."""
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
            for l in range(p):
                acc = 0.0
                for j in range(n):
                    acc += f[oy + j * p + l] * f[o_e + j]
                f[o_th + l] = f[gam + l] * (acc + f[o_z + n + l])
        else:
            for l in range(p):
                f[o_th + l] = f[thm + l]
        for j in range(n):
            acc = 0.0
            for l in range(p):
                acc += f[oy + j * p + l] * f[o_th + l]
            f[o_tau + j] = acc + (f[kth + j] * f[o_tf + j] + f[ksig + j] * f[o_te + j])
        if ci[ADAPTIVE]:
            x = f[xi]
            for l in range(p):
                a1 = 0.0
                a2 = 0.0
                for j in range(n):
                    a1 += f[oyd + j * p + l] * f[o_e + j]
                    a2 += f[oy + j * p + l] * (f[o_tf + j] - f[o_te + j])
                f[o_zd + n + l] = (-a1) - x * a2

    @njit(cache=True)
    def _stage(k, s, ci, f, a_in):
        """Stage s (0…3) of step k for every member; returns the number of live members.

        s = 0 first finishes step k − 1 with a_in = a₄ (when k > 0), checks divergence, then
        evaluates the step-start stage (sampling, τ, log, streaming metrics); s = 1…3 store
        a_s = a_in and evaluate stage s + 1. Afterwards qs, vs, ta hold the plant's input.
        """
        n, nz, p, nb, m, d = ci[N], ci[NZ], ci[P], ci[B], ci[M], ci[D]
        h, bound, qstep, tol = f[S_H], f[S_BOUND], f[S_QSTEP], f[S_TOL]
        (oq, ov, oz, ozs, otc, oa, ozd, oqm, ohist, oe, otf, ote, oth, otx,
         oalive, olast, onrow) = _wofs(n, nz, p, d)
        live = 0
        for b in range(nb):
            w = ci[O_W] + b * ci[WW]
            par = ci[O_PAR] + b * ci[WP]
            lim = par + 4 * n + 2 * p + 2
            pqs = ci[O_PL] + b * n             # plant input: qs, vs, ta of every member
            pvs = pqs + nb * n
            pta = pvs + nb * n
            if f[w + oalive] == 0.0:
                continue
            if s == 0:
                if k > 0:
                    # finish step k-1: v2, v3, v4 recomputed exactly as they were formed
                    ok = True
                    err = 0.0
                    for j in range(n):
                        v1 = f[w + ov + j]
                        a1 = f[w + oa + j]
                        a2 = f[w + oa + n + j]
                        a3 = f[w + oa + 2 * n + j]
                        a4 = a_in[b * n + j]
                        v2 = v1 + 0.5 * h * a1
                        v3 = v1 + 0.5 * h * a2
                        v4 = v1 + h * a3
                        qn = f[w + oq + j] + (h / 6) * (v1 + 2 * v2 + 2 * v3 + v4)
                        vn = v1 + (h / 6) * (a1 + 2 * a2 + 2 * a3 + a4)
                        f[w + oq + j] = qn
                        f[w + ov + j] = vn
                        ej = abs(f[ci[O_REF] + 2 * k * ci[WR] + j] - qn)
                        if not ej <= err:
                            err = ej if not np.isnan(ej) else np.inf
                        if not np.isfinite(vn):
                            ok = False
                    for j in range(nz):
                        zn = f[w + oz + j] + (h / 6) * (f[w + ozd + j] + 2 * f[w + ozd + nz + j]
                                                        + 2 * f[w + ozd + 2 * nz + j]
                                                        + f[w + ozd + 3 * nz + j])
                        f[w + oz + j] = zn
                        if not np.isfinite(zn):
                            ok = False
                    if not (err <= bound) or not ok:
                        f[w + oalive] = 0.0
                        f[w + olast] = k
                        if ci[KEEP_LOG]:
                            row = int(f[w + onrow])
                            lg = ci[O_LOG] + (row * nb + b) * ci[WL]
                            for j in range(n):
                                f[lg + j] = f[w + oq + j]
                                f[lg + n + j] = f[w + ov + j]
                                f[lg + 2 * n + nz + j] = np.nan
                                f[lg + 3 * n + nz + j] = np.nan
                                f[lg + 4 * n + nz + j] = f[w + (oqm if m else oq) + j]
                            for j in range(nz):
                                f[lg + 2 * n + j] = f[w + oz + j]
                            f[ci[O_LOGK] + row * nb + b] = k
                            f[w + onrow] = row + 1
                        continue
                for j in range(n):
                    f[pqs + j] = f[w + oq + j]
                    f[pvs + j] = f[w + ov + j]
                for j in range(nz):
                    f[w + ozs + j] = f[w + oz + j]
                gi = 2 * k
                if m and ci[HOLD_REF]:
                    gi = 2 * (k - k % m)
                if m:
                    if k % m == 0:
                        jj = k // m
                        slot = jj % (d + 1)
                        nrow_noise = ci[O_NOISE] + ((jj % ci[CHUNK]) * nb + b) * n
                        for j in range(n):
                            y = f[w + oq + j]
                            if qstep > 0.0:
                                y = np.round(y / qstep) * qstep
                            f[w + ohist + slot * n + j] = y + f[nrow_noise + j]
                        use = (jj - d) % (d + 1) if jj >= d else 0
                        for j in range(n):
                            f[w + oqm + j] = f[w + ohist + use * n + j]
                        _control(ci, f, w, par, gi, w + oqm, w + ozs, w + otc, w + ozd,
                                 w + oe, w + otf, w + ote, w + oth)
                        for j in range(n):
                            t = f[w + otc + j]
                            f[pta + j] = min(max(t, -f[lim + j]), f[lim + j])
                    else:
                        _control(ci, f, w, par, gi, w + oqm, w + ozs, w + otx, w + ozd,
                                 w + oe, w + otf, w + ote, w + oth)
                else:
                    _control(ci, f, w, par, gi, pqs, w + ozs, w + otc, w + ozd,
                             w + oe, w + otf, w + ote, w + oth)
                    for j in range(n):
                        t = f[w + otc + j]
                        f[pta + j] = min(max(t, -f[lim + j]), f[lim + j])
                if ci[STREAMING]:
                    mt = ci[O_MET] + b * ci[WM]
                    err = 0.0
                    sq = 0.0
                    sat = False
                    for j in range(n):
                        ej = f[ci[O_REF] + 2 * k * ci[WR] + j] - f[w + oq + j]
                        sq += ej * ej
                        if abs(ej) > err:
                            err = abs(ej)
                        tcj = abs(f[w + otc + j])
                        if tcj > f[lim + j]:
                            sat = True
                        if tcj > f[mt + 6 + j]:
                            f[mt + 6 + j] = tcj
                        taj = abs(f[pta + j])
                        if taj > f[mt + 6 + n + j]:
                            f[mt + 6 + n + j] = taj
                    if err >= tol:
                        f[mt] = k
                    f[mt + 1] += sq
                    if k >= ci[K_FINAL] and err > f[mt + 2]:
                        f[mt + 2] = err
                    if k >= ci[K_AFTER5] and err > f[mt + 3]:
                        f[mt + 3] = err
                    if sat:
                        f[mt + 4] += 1
                    f[mt + 5] += 1
                if ci[KEEP_LOG] and (k % ci[LOG_EVERY] == 0 or k == ci[STEPS]):
                    row = int(f[w + onrow])
                    lg = ci[O_LOG] + (row * nb + b) * ci[WL]
                    for j in range(n):
                        f[lg + j] = f[w + oq + j]
                        f[lg + n + j] = f[w + ov + j]
                        f[lg + 2 * n + nz + j] = f[w + otc + j]
                        f[lg + 3 * n + nz + j] = f[pta + j]
                        f[lg + 4 * n + nz + j] = f[w + (oqm if m else oq) + j]
                    for j in range(nz):
                        f[lg + 2 * n + j] = f[w + oz + j]
                    f[ci[O_LOGK] + row * nb + b] = k
                    f[w + onrow] = row + 1
            else:
                for j in range(n):
                    f[w + oa + (s - 1) * n + j] = a_in[b * n + j]
                c = h if s == 3 else 0.5 * h
                # stage s+1 state from the stage-s derivative: v_s is the stage-s velocity
                for j in range(n):
                    vsj = f[pvs + j]
                    f[pqs + j] = f[w + oq + j] + c * vsj
                    f[pvs + j] = f[w + ov + j] + c * a_in[b * n + j]
                for j in range(nz):
                    f[w + ozs + j] = f[w + oz + j] + c * f[w + ozd + (s - 1) * nz + j]
                gi = 2 * k + (2 if s == 3 else 1)
                if m and ci[HOLD_REF]:
                    gi = 2 * (k - k % m)
                ozd_s = w + ozd + s * nz
                if m:
                    _control(ci, f, w, par, gi, w + oqm, w + ozs, w + otx, ozd_s,
                             w + oe, w + otf, w + ote, w + oth)
                else:
                    _control(ci, f, w, par, gi, pqs, w + ozs, w + otc, ozd_s,
                             w + oe, w + otf, w + ote, w + oth)
                    for j in range(n):
                        t = f[w + otc + j]
                        f[pta + j] = min(max(t, -f[lim + j]), f[lim + j])
                    # keep τ_cmd of the step start for the log: recomputed at the next s = 0
            live += 1
        return live


def _member_parameters(controller, n: int, limit: np.ndarray) -> np.ndarray:
    """[K_ϑ, K_σ, σ, A, B, Γ, ξ, θ_model, τ_max] of one controller (the kernel's layout)."""
    g = controller.gains
    p = controller.regressor.num_parameters
    if isinstance(controller, AdaptiveOFT):
        gamma, theta_model = np.asarray(g.adaptation_gain, float), np.zeros(p)
    else:
        gamma, theta_model = np.zeros(p), controller.theta_model
    return np.concatenate([g.k_damping, g.k_stiffness, [g.sigma], g.filter_pole, g.filter_gain,
                           gamma, [g.xi], theta_model, limit]).astype(float)


def integrate(plan, controllers, robot, q, v, z, seeds, raw, threads: int = 1,
              keep_log: bool = True, streaming: bool = False, noise_block: int = 1024):
    """Run the loop of `simulation.integrate_numpy` with the compiled kernel.

    One member uses ``pin.aba``; several use ``pin.abaInParallel(threads, ModelPool)``.
    Fills and returns `raw` (log rows, statuses, streaming metrics, wall time).
    """
    c0 = controllers[0]
    nb, n, nz = len(controllers), plan.n, plan.nz
    adaptive = isinstance(c0, AdaptiveOFT)
    reg = c0.regressor
    p = reg.num_parameters
    d, m = plan.delay, plan.per_sample
    ref = plan.ref
    G = len(plan.grid)
    y = ref.regressor if ref.regressor is not None else reg.matrix(ref.q, ref.qd, ref.qdd)
    blocks = [ref.q, y.reshape(G, n * p)]
    if adaptive:
        blocks.append(ref.regressor_rate.reshape(G, n * p))
    ref_table = np.concatenate(blocks, axis=1)
    par = np.stack([_member_parameters(c, n, plan.limit) for c in controllers])
    wofs = _offsets_w(n, nz, p, d)
    ww = wofs["width"]
    chunk = max(1, min(noise_block, plan.steps // max(m, 1) + 1)) if m else 1
    rows_n = raw.q.shape[0] if keep_log else 1
    wl = 5 * n + nz
    wm = raw.stream.shape[1]
    sizes = [4, ref_table.size, par.size, nb * ww, chunk * nb * n, rows_n * nb * wl, rows_n * nb,
             nb * wm, 3 * nb * n]
    offs = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    f = np.zeros(int(offs[-1]))
    f[0:4] = [plan.h, plan.error_bound, plan.qstep, SETTLE_TOLERANCE_RAD]
    f[offs[1]:offs[2]] = ref_table.ravel()
    f[offs[2]:offs[3]] = par.ravel()
    W = f[offs[3]:offs[4]].reshape(nb, ww)
    NOISE = f[offs[4]:offs[5]].reshape(chunk, nb, n)
    LOG = f[offs[5]:offs[6]].reshape(rows_n, nb, wl)
    LOGK = f[offs[6]:offs[7]].reshape(rows_n, nb)
    MET = f[offs[7]:offs[8]].reshape(nb, wm)
    PL = f[offs[8]:offs[9]].reshape(3, nb, n)
    LOG[:] = np.nan
    LOGK[:] = -1
    MET[:] = raw.stream
    W[:, wofs["q"]:wofs["q"] + n] = q
    W[:, wofs["v"]:wofs["v"] + n] = v
    W[:, wofs["z"]:wofs["z"] + nz] = z
    W[:, wofs["alive"]] = 1.0
    W[:, wofs["last"]] = plan.steps
    ci = np.zeros(NCI, dtype=np.int64)
    ci[[N, P, NZ, B, ADAPTIVE, M, D, LOG_EVERY, STEPS, CHUNK, K_FINAL, K_AFTER5]] = [
        n, p, nz, nb, int(adaptive), m, d, plan.log_every, plan.steps, chunk,
        plan.final_window_start, plan.after5_start]
    ci[[O_REF, WR, O_PAR, WP, O_W, WW, O_NOISE, O_LOG, WL, O_LOGK, R, O_MET, WM]] = [
        offs[1], ref_table.shape[1], offs[2], par.shape[1], offs[3], ww, offs[4], offs[5], wl,
        offs[6], rows_n, offs[7], wm]
    ci[KEEP_LOG], ci[STREAMING], ci[O_PL] = int(keep_log), int(streaming), offs[8]
    ci[HOLD_REF] = int(plan.hold_reference)

    noise = None
    if m and plan.noise_std > 0:
        noise = MeasurementNoise(SensorModel(sample_rate_hz=1.0, noise_std_rad=plan.noise_std),
                                 n, seeds=seeds, block=chunk)

    qs, vs, ta = PL[0], PL[1], PL[2]
    if nb == 1:
        model, data, aba, world = robot.model, robot.data, pin.aba, pin.Convention.WORLD
        q1, v1, t1 = qs[0], vs[0], ta[0]
    else:
        pool = pin.ModelPool(robot.model, max(threads, 1))
        acc = np.zeros((nb, n))
        a_flat = acc.reshape(-1)
        qsT, vsT, taT, accT = qs.T, vs.T, ta.T, acc.T
        par_aba = pin.abaInParallel
    stage = _stage
    a = np.zeros(nb * n)
    steps = plan.steps
    start = time.perf_counter()
    with np.errstate(all="ignore"):
        for k in range(steps + 1):
            if noise is not None and k % m == 0 and (k // m) % chunk == 0:
                noise.start = (k // m) - chunk
                noise.refill()
                NOISE[:] = noise.values
            if stage(k, 0, ci, f, a) == 0 or k == steps:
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
    raw.wall_time_s = time.perf_counter() - start
    raw.backend = "numba"
    if keep_log:
        raw.q[:] = LOG[:, :, 0:n]
        raw.v[:] = LOG[:, :, n:2 * n]
        raw.z[:] = LOG[:, :, 2 * n:2 * n + nz]
        raw.tau_cmd[:] = LOG[:, :, 2 * n + nz:3 * n + nz]
        raw.tau_applied[:] = LOG[:, :, 3 * n + nz:4 * n + nz]
        raw.q_meas[:] = LOG[:, :, 4 * n + nz:]
        raw.log_step[:] = LOGK.astype(np.int64)
    raw.rows[:] = W[:, wofs["nrow"]].astype(np.int64)
    raw.status[:] = (W[:, wofs["alive"]] == 0.0).astype(np.int64)
    raw.last_step[:] = W[:, wofs["last"]].astype(np.int64)
    raw.stream[:] = MET
    return raw
