"""Batched simulation: many runs sharing a robot, a trajectory and a controller type.

Members may differ in their controller (gains, θ̂(0), fixed model), their initial conditions
(q0_offset, v0) and their sensor's noise seed. The state arrays carry a batch axis B, the
controller is evaluated for all members at once (the compiled kernel, or the controller's
vectorised ``evaluate``), and the plant goes through ``pin.abaInParallel`` with a
``pin.ModelPool``. Member b reproduces ``simulate(robot, controllers[b], options[b])``:
bit for bit on the numba backend, to rounding (≲ 1e-12) on the numpy backend.

Memory: the log keeps every `log_every`-th step (``keep_log=False`` keeps only the first and
last), while full-rate summary metrics are accumulated while the loop runs (`BatchResult.metrics`),
so a 1000-run batch never holds 1000 full-rate trajectories.

Batched ABA uses OpenMP threads; while the main thread runs Python between two calls the
workers should sleep rather than spin: ``import oft_control`` sets ``OMP_WAIT_POLICY=PASSIVE``
unless it is set already (it only works if pinocchio was not imported before oft_control).
"""

from __future__ import annotations

import copy
import logging
import os
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np
import pinocchio as pin

from .controllers.adaptive_oft import AdaptiveOFT, FixedModelOFT
from .controllers.base import Controller
from .controllers.gains import OFTGains
from .errors import ConfigError
from .regressor import Regressor
from .results import SimResult
from .robot import Robot
from .sensing import MeasurementNoise
from .simulation import (Plan, RawRun, SimulationOptions, build_result, check_compatible,
                         choose_backend, controller_function, initial_conditions,
                         integrate_numpy, make_plan, new_raw, post_sample_function,
                         reference_rows)

log = logging.getLogger(__name__)

_SHARED_OPTIONS = ("duration", "dt", "error_bound", "log_every", "backend")
_SHARED_SENSOR = ("sample_rate_hz", "encoder_counts_per_rev", "noise_std_rad", "delay_samples")


@dataclass
class BatchResult:
    """The outcome of `simulate_batch`.

    Attributes:
        metrics: one dict per member with the keys of `results.compute_metrics`, accumulated
            at the full RK4 rate (a diverged member has ``final_error_rad`` = NaN: its window
            is not complete).
        wall_time_s: wall time of the integration loop, s.
        backend: ``numba`` or ``numpy``.
        log_every: steps between logged samples (see `member`).
    """

    metrics: list[dict]
    wall_time_s: float
    backend: str
    log_every: int
    plan: Plan
    raw: RawRun
    robot: Robot
    controllers: list[Controller]
    options: list[SimulationOptions]
    regressor: Regressor | None = None

    def __len__(self) -> int:
        return len(self.controllers)

    @property
    def status(self) -> list[str]:
        """``ok`` or ``diverged`` per member."""
        return [m["status"] for m in self.metrics]

    def member(self, b: int) -> SimResult:
        """Member b as a `SimResult` built from the (decimated) log."""
        if not 0 <= b < len(self):
            raise ConfigError(f"member {b} does not exist; the batch has {len(self)} members "
                              f"(0…{len(self) - 1})")
        return build_result(self.plan, self.raw, b, self.robot, self.controllers[b],
                            self.options[b], self.regressor, {"batch_member": b})

    def column(self, key: str) -> np.ndarray:
        """One metric over all members as an array (None → NaN), e.g. ``final_error_rad``."""
        if key not in self.metrics[0]:
            raise ConfigError(f"unknown metric {key!r}; valid: {sorted(self.metrics[0])}")
        return np.array([np.nan if m[key] is None else m[key] for m in self.metrics], dtype=float)


def member_options(options: SimulationOptions | Sequence[SimulationOptions],
                   size: int) -> list[SimulationOptions]:
    """Per-member options; everything but q0_offset, v0 and the sensor seed must agree."""
    if isinstance(options, SimulationOptions):
        return [options] * size
    options = list(options)
    if len(options) != size:
        raise ConfigError(f"{len(options)} options for {size} controllers (give one "
                          f"SimulationOptions, or one per member)")
    first = options[0]
    for b, o in enumerate(options):
        if not isinstance(o, SimulationOptions):
            raise ConfigError(f"options[{b}] = {o!r} is not a SimulationOptions")
        for name in _SHARED_OPTIONS:
            if getattr(o, name) != getattr(first, name):
                raise ConfigError(f"options[{b}].{name} = {getattr(o, name)!r} differs from "
                                  f"options[0].{name} = {getattr(first, name)!r}; batch members "
                                  f"may differ only in q0_offset, v0 and sensor.seed")
        for name in _SHARED_SENSOR:
            if getattr(o.sensor, name) != getattr(first.sensor, name):
                raise ConfigError(f"options[{b}].sensor.{name} = {getattr(o.sensor, name)!r} "
                                  f"differs from options[0]'s {getattr(first.sensor, name)!r}; "
                                  f"only the sensor seed may differ between members")
    return options


def _check_shared_reference(controllers: Sequence[Controller]) -> None:
    c0 = controllers[0]
    for b, c in enumerate(controllers):
        if type(c) is not type(c0):
            raise ConfigError(f"controllers[{b}] is a {type(c).__name__}, controllers[0] a "
                              f"{type(c0).__name__}; a batch shares one controller type")
        if c.trajectory.to_dict() != c0.trajectory.to_dict():
            raise ConfigError(f"controllers[{b}] follows trajectory {c.trajectory.name!r}, "
                              f"controllers[0] {c0.trajectory.name!r}; a batch shares its "
                              f"trajectory")
        r, r0 = getattr(c, "regressor", None), getattr(c0, "regressor", None)
        if r is not r0 and not (type(r) is type(r0) and getattr(r, "__dict__", None) is not None
                                and _plain_equal(vars(r), vars(r0))):
            raise ConfigError(f"controllers[{b}] has another regressor than controllers[0]; "
                              f"a batch shares one regressor object")
        if c.state_size != c0.state_size:
            raise ConfigError(f"controllers[{b}] has state size {c.state_size}, "
                              f"controllers[0] {c0.state_size}")


def _plain_equal(a: dict, b: dict) -> bool:
    """Equality of two attribute dicts made of numbers and arrays (False for anything else)."""
    if a.keys() != b.keys():
        return False
    for k in a:
        x, y = a[k], b[k]
        if isinstance(x, (int, float, str)) and isinstance(y, (int, float, str)):
            if x != y:
                return False
        elif isinstance(x, np.ndarray) and isinstance(y, np.ndarray):
            if x.shape != y.shape or not np.array_equal(x, y):
                return False
        else:
            return False
    return True


def stack_controllers(controllers: Sequence[Controller]):
    """One controller evaluating every member at once, or None if the type cannot be stacked.

    The same object B times is itself; the OFT controllers get gains with a leading batch
    axis; a controller class with a ``stack(controllers)`` classmethod provides its own.
    """
    c0 = controllers[0]
    if all(c is c0 for c in controllers):
        return c0
    if hasattr(type(c0), "stack"):
        return type(c0).stack(list(controllers))
    if type(c0) not in (AdaptiveOFT, FixedModelOFT):
        return None
    gains = [c.gains for c in controllers]

    def rows(name):
        return np.stack([np.asarray(getattr(g, name), float) for g in gains])

    stacked_gains = OFTGains(
        k_damping=rows("k_damping"), k_stiffness=rows("k_stiffness"),
        sigma=np.array([g.sigma for g in gains])[:, None], filter_pole=rows("filter_pole"),
        filter_gain=rows("filter_gain"),
        adaptation_gain=(rows("adaptation_gain") if type(c0) is AdaptiveOFT
                         else np.zeros((len(gains), 0))),
        xi=np.array([g.xi for g in gains])[:, None])
    s = copy.copy(c0)
    s.feedback = copy.copy(c0.feedback)
    s.gains = s.feedback.gains = stacked_gains
    if type(c0) is AdaptiveOFT:
        s.theta_initial = np.stack([c.theta_initial for c in controllers])
    else:
        theta = np.stack([c.theta_model for c in controllers])        # (B, p)
        base_reference = Controller.reference.__get__(s)

        def reference(t, _theta=theta, _reg=c0.regressor):
            r = base_reference(t)
            y = _reg.matrix(r.q, r.qd, r.qdd)                          # (T, n, p)
            tau_d = (y[:, None] @ _theta[None, :, :, None])[..., 0]    # (T, B, n)
            return type(r)(r.t, r.q, r.qd, r.qdd, r.qddd, torque=tau_d)
        s.theta_model = theta
        s.reference = reference
    return s


def simulate_batch(robot: Robot, controllers: Sequence[Controller],
                   options: SimulationOptions | Sequence[SimulationOptions] | None = None,
                   threads: int | None = None, keep_log: bool = True,
                   regressor: Regressor | None = None, workers: int = 1) -> BatchResult:
    """Simulate B closed loops at once; member b equals ``simulate(robot, controllers[b], options[b])``.

    Args:
        robot: the shared plant.
        controllers: one controller per member (same type, trajectory and regressor).
        options: one `SimulationOptions` for all, or one per member (differing only in
            q0_offset, v0 and sensor.seed).
        threads: OpenMP threads of ``abaInParallel`` (default: the number of CPUs for 256
            members or more, else 1 — below that the threads cost more than they save).
        keep_log: keep the (decimated, `log_every`) trajectories; False keeps only the first
            and the last step of each member (metrics are full-rate either way).
        regressor: expresses the plant's θ for the results (default: the controllers').
        workers: split the members over this many processes (``spawn``), each running its
            share as a batch with `threads` ABA threads (default 1 thread per worker). Results
            are the same as in one process; on a busy machine processes degrade gracefully
            where OpenMP threads stall at every barrier. Robot, controllers and options are
            pickled to the workers (controller classes must be importable, not local).
    """
    controllers = list(controllers)
    if not controllers:
        raise ConfigError("simulate_batch needs at least one controller")
    opts = member_options(options or SimulationOptions(), len(controllers))
    opts = [o.validated(robot.nv) for o in opts]
    for c in controllers:
        check_compatible(robot, c)
    _check_shared_reference(controllers)
    if threads is None:       # one ABA thread per worker process; all CPUs for one big batch
        threads = (os.cpu_count() or 1) if len(controllers) >= 256 and workers == 1 else 1
    threads = int(threads)
    if threads < 1:
        raise ConfigError(f"threads = {threads} must be ≥ 1")
    if not keep_log:
        opts = [replace(o, log_every=max(o.num_steps, 1)) for o in opts]
    nb = len(controllers)
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise ConfigError(f"workers = {workers!r} must be a whole number ≥ 1")
    if workers > 1 and nb >= 2:
        return _simulate_in_processes(robot, controllers, opts, threads, regressor,
                                      min(int(workers), nb))
    backend = choose_backend(opts[0].backend, controllers)
    stacked = None
    if backend == "numpy":
        stacked = stack_controllers(controllers)
    plan = make_plan(robot, stacked if stacked is not None else controllers[0], opts[0])
    if stacked is not None and stacked is not controllers[0]:
        # the members' own reference (no per-member τ_d) for results and initial states
        plan_ref_member = controllers[0].reference(plan.grid)
    else:
        plan_ref_member = plan.ref
    member_plan = replace(plan, ref=plan_ref_member)
    q, v, z = initial_conditions(member_plan, controllers, opts)
    raw = new_raw(plan, nb)
    seeds = [o.sensor.seed for o in opts]
    if backend == "numba":
        from . import kernels
        raw = kernels.integrate(plan, controllers, robot, q, v, z, seeds, raw, threads=threads,
                                streaming=True)
    else:
        noise = (MeasurementNoise(opts[0].sensor, plan.n, seeds=seeds) if plan.per_sample
                 else None)
        rows = reference_rows(plan.ref)
        if stacked is not None:
            ctrl = controller_function(stacked, rows)
            post = post_sample_function(stacked, rows)
        else:
            member_rows = reference_rows(plan_ref_member)
            funcs = [controller_function(c, member_rows) for c in controllers]

            def ctrl(i, qm, vm, zz):
                outs = [f(i, qm[b], vm[b], zz[b]) for b, f in enumerate(funcs)]
                return (np.stack([o[0] for o in outs]),
                        np.stack([np.asarray(o[1], float) for o in outs]))
            posts = [post_sample_function(c, member_rows) for c in controllers]

            def post_each(i, qm, zz):
                return np.stack([zz[b] if p is None else np.asarray(p(i, qm[b], zz[b]), float)
                                 for b, p in enumerate(posts)])
            post = post_each if any(p is not None for p in posts) else None
        raw = integrate_numpy(plan, ctrl, parallel_plant(robot, nb, threads), q, v, z, noise,
                              raw, streaming=True, post_sample=post)
    metrics = [_member_metrics(member_plan, raw, b, controllers[b], robot, regressor)
               for b in range(nb)]
    return BatchResult(metrics=metrics, wall_time_s=raw.wall_time_s, backend=raw.backend,
                       log_every=opts[0].log_every, plan=member_plan, raw=raw, robot=robot,
                       controllers=controllers, options=opts, regressor=regressor)


def _chunk(robot, controllers, opts, threads, regressor):
    """Worker process: one share of a batch (opts already validated, logging decided)."""
    part = simulate_batch(robot, controllers, opts, threads=threads, regressor=regressor)
    return part.raw, part.metrics


def _simulate_in_processes(robot, controllers, opts, threads, regressor, workers) -> BatchResult:
    """`simulate_batch` with the members split over `workers` spawned processes."""
    import multiprocessing
    import time as _time
    shares = np.array_split(np.arange(len(controllers)), workers)
    per_worker = int(threads) if threads is not None else 1
    start = _time.perf_counter()
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    ctx = multiprocessing.get_context("spawn")
    # ProcessPoolExecutor, not multiprocessing.Pool: a worker that dies while starting (the
    # classic spawn pitfall: a script without an ``if __name__ == "__main__":`` guard re-runs
    # its top level in every child) then fails the call instead of being restarted forever.
    try:
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            parts = list(pool.map(_chunk, *zip(*[(robot, [controllers[i] for i in idx],
                                                  [opts[i] for i in idx], per_worker, regressor)
                                                 for idx in shares])))
    except BrokenProcessPool:
        raise ConfigError(
            f"the {workers} worker processes of simulate_batch died while starting; a script "
            f"that uses workers > 1 must run its top-level code under "
            f"'if __name__ == \"__main__\":' (processes are spawned and re-import the "
            f"script), or use workers=1") from None
    wall = _time.perf_counter() - start
    raws = [p[0] for p in parts]
    rows = max(r.q.shape[0] for r in raws)
    if any(r.q.shape[0] != rows for r in raws):
        raise RuntimeError("batch shares disagree on the log size")     # cannot happen
    cat1 = lambda name: np.concatenate([getattr(r, name) for r in raws], axis=1)  # noqa: E731
    cat0 = lambda name: np.concatenate([getattr(r, name) for r in raws], axis=0)  # noqa: E731
    raw = RawRun(q=cat1("q"), v=cat1("v"), z=cat1("z"), tau_cmd=cat1("tau_cmd"),
                 tau_applied=cat1("tau_applied"), q_meas=cat1("q_meas"),
                 log_step=cat1("log_step"), rows=cat0("rows"), status=cat0("status"),
                 last_step=cat0("last_step"), stream=cat0("stream"), wall_time_s=wall,
                 backend=raws[0].backend)
    metrics = [m for p in parts for m in p[1]]
    for m in metrics:
        m["wall_time_s"] = wall
    plan = make_plan(robot, controllers[0], opts[0])
    return BatchResult(metrics=metrics, wall_time_s=wall, backend=raw.backend,
                       log_every=opts[0].log_every, plan=plan, raw=raw, robot=robot,
                       controllers=list(controllers), options=list(opts), regressor=regressor)


def parallel_plant(robot: Robot, size: int, threads: int):
    """``plant(q, v, τ) -> a`` on (B, n) arrays through ``pin.abaInParallel`` (WORLD convention)."""
    pool = pin.ModelPool(robot.model, max(threads, 1))
    aba = pin.abaInParallel

    def plant(q, v, tau):
        out = np.empty((size, robot.nv))
        aba(threads, pool, np.ascontiguousarray(q).T, np.ascontiguousarray(v).T,
            np.ascontiguousarray(tau).T, out.T)
        return out
    return plant


def _member_metrics(plan: Plan, raw: RawRun, b: int, controller: Controller, robot: Robot,
                    regressor: Regressor | None) -> dict:
    """`compute_metrics` keys from the streaming accumulators of member b."""
    n = plan.n
    st = raw.stream[b]
    ok = raw.status[b] == 0
    last = int(raw.last_step[b])
    t = plan.grid[::2]
    end = float(t[last])
    samples = max(st[5], 1.0)
    above = int(st[0])
    if not ok or above == last:
        settling = None
    else:
        settling = float(t[above]) if above >= 0 else 0.0
    rows = int(raw.rows[b])
    theta_final: list = []
    if rows:
        k = int(raw.log_step[rows - 1, b])
        ref = plan.ref.row(2 * k)
        th = controller.parameter_estimate(ref, raw.q_meas[rows - 1, b], raw.z[rows - 1, b])
        theta_final = [] if th is None else np.asarray(th).tolist()
    own = regressor or getattr(controller, "regressor", None)
    theta_true = own.true_parameters(robot).tolist() if own is not None else []
    message = ""
    if not ok:
        message = f"stopped at t = {last * plan.h:.3f} s: tracking error exceeds the bound " \
                  f"{plan.error_bound:.3g} rad or the state is not finite"
    sat_fraction = float(st[4] / samples)
    return {
        "status": "ok" if ok else "diverged",
        "message": message,
        "duration_s": end,
        "final_error_rad": float(st[2]) if ok else float("nan"),
        "settling_time_s": settling,
        "max_error_after_5s_rad": float(st[3]) if plan.after5_start <= last else None,
        "rms_error_rad": float(np.sqrt(st[1] / (samples * n))),
        "peak_torque_cmd_Nm": st[6:6 + n].tolist(),
        "peak_torque_applied_Nm": st[6 + n:6 + 2 * n].tolist(),
        "torque_limit_Nm": plan.limit.tolist(),
        "saturated_fraction": sat_fraction,
        "saturated_time_s": sat_fraction * end,
        "theta_true": theta_true,
        "theta_hat_final": theta_final,
        "wall_time_s": raw.wall_time_s,
    }
