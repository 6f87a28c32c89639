"""The compiled loop driven from Python: the buffer of a run, the noise, the time loop with
one ABA call per RK4 stage (one member or a batch over threads), another engine's plant
step (`integrate_external`), and the results copied back into the `RawRun`."""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin

from ...errors import ConfigError
from ...results.metrics import SETTLE_TOLERANCE_RAD
from ..options import on_step_every
from ..sensor import MeasurementNoise, SensorModel
from .ahead_of_time import entry_points
from .layout import (
    ADAPTIVE,
    CHUNK,
    CONFIG,
    FRICTION,
    HOLD_REF,
    K_AFTER,
    K_FINAL,
    KEEP_LOG,
    LOG_EVERY,
    LOG_ROW,
    NZ,
    O_FRIC,
    O_LOG,
    O_LOGK,
    O_MET,
    O_NOISE,
    O_PAR,
    O_PL,
    O_REF,
    O_W,
    SCALARS,
    STEPS,
    STREAMING,
    W_ALIVE,
    W_LAST,
    W_NROW,
    W_Q,
    W_V,
    W_Z,
    WL,
    WM,
    WORK_OFFSETS,
    WP,
    WR,
    WW,
    B,
    D,
    M,
    N,
    P,
    R,
    log_offsets,
    member_parameters,
    work_offsets,
)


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
    par = np.stack([member_parameters(c, plan.limit) for c in controllers])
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
    stage = entry_points().stage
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
    MuJoCo plant): per step one kernel call for the four RK4 stages of z (`_step_external`)
    and one engine step with sat(τ_j) held. Fills and returns `raw` like `integrate`."""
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
    advance, step, state = entry_points().step_external, engine.step, engine.state
    every, f64 = on_step_every(plan.h), np.float64
    start = time.perf_counter()
    with np.errstate(all="ignore"):
        for k in range(plan.steps + 1):
            if noise is not None and k % m == 0 and (k // m) % chunk == 0:
                noise.refill()              # in order: block k // m of every member
                view["noise"][:] = noise.values
            if k > 0:                       # float64 (n,) arrays, as the kernel reads them
                q_now, v_now = state()
                q_now, v_now = np.asarray(q_now, dtype=f64), np.asarray(v_now, dtype=f64)
                if q_now.shape != (n,) or v_now.shape != (n,):
                    raise ConfigError(f"engine {type(engine).__name__}.state() gave q, v of "
                                      f"shapes {q_now.shape}, {v_now.shape}; expected ({n},) "
                                      f"each (one value per joint)",
                                      value=(q_now.shape, v_now.shape), valid=(n,))
            # stage 0 at the engine's state, then (alive, not the last step) stages 1…3 of z
            alive = advance(k, ci, f, q_now, v_now, zero) != 0
            if on_step is not None and alive and k % every == 0:
                on_step(k * plan.h, q_now)
            if not alive or k == plan.steps:
                break
            step(tau)
    raw.wall_time_s = time.perf_counter() - start
    raw.backend = "numba"
    _unpack(raw, view, True, n, nz)
    return raw
