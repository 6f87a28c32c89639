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

Batched ABA uses OpenMP threads; while the main thread runs Python between two calls they
should sleep rather than spin (``OMP_WAIT_POLICY=PASSIVE``). libgomp reads that variable when
it is loaded (with pinocchio), so the library sets it only where it still takes effect: for
the worker processes `simulate_batch` spawns (unless set already), and in the ``oft``
command before anything is imported. A script that runs big in-process batches with
``threads > 1`` should export it before starting Python (`oft bench` reminds you).
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from ..controllers.base import Controller
from ..errors import ConfigError
from ..model.robot import Robot
from ..regressor.base import Regressor
from ..results.metrics import PEAK_CMD, metrics_from_accumulators
from ..results.sim_result import SimResult
from .options import SimulationOptions
from .plan import Plan, RawRun, check_compatible, initial_conditions, make_plan, new_raw
from .plant import PinocchioPlant, as_plant
from .run import (
    build_result,
    check_step,
    choose_backend,
    controller_function,
    integrate_numpy,
    lag_function,
    post_sample_function,
    reference_rows,
    run_status,
)
from .sensor import MeasurementNoise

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
    robot: PinocchioPlant
    controllers: Sequence[Controller]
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
    """One controller evaluating every member at once (`Controller.stack`), or None."""
    return type(controllers[0]).stack(list(controllers))


def simulate_batch(robot: Robot | PinocchioPlant, controllers: Sequence[Controller],
                   options: SimulationOptions | Sequence[SimulationOptions] | None = None,
                   threads: int | None = None, keep_log: bool = True,
                   regressor: Regressor | None = None, workers: int = 1) -> BatchResult:
    """Simulate B closed loops at once; member b equals ``simulate(robot, controllers[b], options[b])``.

    Args:
        robot: the shared plant (a `Robot` or a `PinocchioPlant` with friction/lag).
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
    plant = as_plant(robot)
    controllers, opts, threads = _checked(plant, list(controllers), options, threads, keep_log,
                                          workers)
    nb = len(controllers)
    if workers > 1 and nb >= 2:
        return _simulate_in_processes(plant, controllers, opts, threads, regressor,
                                      min(int(workers), nb))
    backend = choose_backend(opts[0].backend, controllers, plant)
    stacked = stack_controllers(controllers) if backend == "numpy" else None
    plan = make_plan(plant.robot, stacked if stacked is not None else controllers[0], opts[0])
    if stacked is not None and stacked is not controllers[0]:
        # the members' own reference (no per-member τ_d) for results and initial states
        member_plan = replace(plan, ref=controllers[0].reference(plan.grid))
    else:
        member_plan = plan
    q, v, z = initial_conditions(member_plan, controllers, opts)
    raw = new_raw(plan, nb)
    seeds = [o.sensor.seed for o in opts]
    if backend == "numba":
        from . import kernels
        raw = kernels.integrate(plan, controllers, plant, q, v, z, seeds, raw, threads=threads,
                                streaming=True)
    else:
        noise = (MeasurementNoise(opts[0].sensor, plan.n, seeds=seeds) if plan.per_sample
                 else None)
        ctrl, post = _numpy_functions(plan, member_plan, controllers, stacked)
        w = None
        if plant.has_lag:
            from .run import initial_torque
            w = np.stack([initial_torque(plant, member_plan, c, q[b:b + 1], z[b:b + 1])[0]
                          for b, c in enumerate(controllers)])
        raw = integrate_numpy(plan, ctrl, plant.accelerations(nb, threads), q, v, z, noise,
                              raw, streaming=True, post_sample=post, lag=lag_function(plant),
                              w=w)
    metrics = [_member_metrics(member_plan, raw, b, controllers[b], plant, regressor)
               for b in range(nb)]
    return BatchResult(metrics=metrics, wall_time_s=raw.wall_time_s, backend=raw.backend,
                       log_every=opts[0].log_every, plan=member_plan, raw=raw, robot=plant,
                       controllers=controllers, options=opts, regressor=regressor)


def _checked(plant: PinocchioPlant, controllers, options, threads, keep_log, workers):
    """Validated (controllers, per-member options, ABA threads) of a batch."""
    if not controllers:
        raise ConfigError("simulate_batch needs at least one controller")
    robot = plant.robot
    opts = member_options(options or SimulationOptions(), len(controllers))
    opts = [o.validated(robot.nv) for o in opts]
    for c in controllers:
        check_compatible(robot, c)
        check_step(c, opts[0])
    plant.check_lag_step(opts[0].effective_dt)
    _check_shared_reference(controllers)
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise ConfigError(f"workers = {workers!r} must be a whole number ≥ 1")
    if threads is None:       # one ABA thread per worker process; all CPUs for one big batch
        threads = (os.cpu_count() or 1) if len(controllers) >= 256 and workers == 1 else 1
    threads = int(threads)
    if threads < 1:
        raise ConfigError(f"threads = {threads} must be ≥ 1")
    if not keep_log:
        opts = [replace(o, log_every=max(o.num_steps, 1)) for o in opts]
    c0 = controllers[0]
    p = getattr(getattr(c0, "regressor", None), "num_parameters", 0)
    opts[0].check_memory(robot.nv, c0.state_size, p, members=len(controllers))
    return controllers, opts, threads


def _numpy_functions(plan: Plan, member_plan: Plan, controllers, stacked):
    """(ctrl, post_sample) of the numpy loop over a batch: the stacked controller, or each
    member's own controller evaluated in turn."""
    if stacked is not None:
        rows = reference_rows(plan.ref)
        return controller_function(stacked, rows), post_sample_function(stacked, rows)
    member_rows = reference_rows(member_plan.ref)
    funcs = [controller_function(c, member_rows) for c in controllers]
    posts = [post_sample_function(c, member_rows) for c in controllers]

    def ctrl(i, qm, vm, zz):
        outs = [f(i, qm[b], vm[b], zz[b]) for b, f in enumerate(funcs)]
        return (np.stack([o[0] for o in outs]),
                np.stack([np.asarray(o[1], float) for o in outs]))

    def post_each(i, qm, zz):
        return np.stack([zz[b] if p is None else np.asarray(p(i, qm[b], zz[b]), float)
                         for b, p in enumerate(posts)])
    return ctrl, (post_each if any(p is not None for p in posts) else None)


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
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")    # inherited by the spawned workers
    # ProcessPoolExecutor, not multiprocessing.Pool: a worker that dies while starting (the
    # classic spawn pitfall: a script without an ``if __name__ == "__main__":`` guard re-runs
    # its top level in every child) then fails the call instead of being restarted forever.
    try:
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            futures = pool.map(_chunk, *zip(*[(robot, [controllers[i] for i in idx],
                                               [opts[i] for i in idx], per_worker, regressor)
                                              for idx in shares]))
            plan = make_plan(robot.robot, controllers[0], opts[0])   # while the workers run
            parts = list(futures)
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
        raise AssertionError("batch shares disagree on the log size")   # cannot happen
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
    return BatchResult(metrics=metrics, wall_time_s=wall, backend=raw.backend,
                       log_every=opts[0].log_every, plan=plan, raw=raw, robot=robot,
                       controllers=list(controllers), options=list(opts), regressor=regressor)


def _member_metrics(plan: Plan, raw: RawRun, b: int, controller: Controller,
                    plant: PinocchioPlant, regressor: Regressor | None) -> dict:
    """`metrics.compute_metrics` keys from the accumulators of member b."""
    n = plan.n
    acc = raw.stream[b]
    last = int(raw.last_step[b])
    status, message = run_status(plan, raw, b, acc[PEAK_CMD:PEAK_CMD + n])
    theta_final: list = []
    rows = int(raw.rows[b])
    if rows:
        k = int(raw.log_step[rows - 1, b])
        th = controller.parameter_estimate(plan.ref.row(2 * k), raw.q_meas[rows - 1, b],
                                           raw.z[rows - 1, b])
        theta_final = [] if th is None else np.asarray(th).tolist()
    own = regressor or getattr(controller, "regressor", None)
    out: dict[str, object] = {"status": status, "message": message}
    out.update(metrics_from_accumulators(acc, plan.step_times, last, raw.status[b] == 0,
                                         plan.limit))
    out.update({"theta_true": (own.plant_parameters(plant.robot, plant.friction).tolist()
                               if own is not None else []),
                "theta_hat_final": theta_final, "wall_time_s": raw.wall_time_s})
    return out
