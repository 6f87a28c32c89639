"""The simulation's own timings: a 20 s run of one arm (wall, CPU, loop, the share of
``pin.aba``, the kernel, the Y_d precompute, the numpy backend) and a batch's throughput."""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from ..controllers import AdaptiveOFT
from ..errors import ConfigError
from ..model.robot import Robot
from ..regressor.base import Regressor
from ..results.metrics import FINAL_ERROR, SATURATED_FRACTION, STATUS
from ..simulation import SimulationOptions, simulate, simulate_batch
from ..simulation.plan import make_plan

ROBOTS = ("two_link", "ur5", "panda")
"""The arms of the benchmark."""


@dataclass
class Setup:
    """A robot and an adaptive OFT controller ready to simulate."""

    robot: Robot
    regressor: Regressor
    controller: AdaptiveOFT
    note: str


def make_setup(name: str, duration: float = 20.0) -> Setup:
    """The benchmark's closed loop for one robot: exactly what ``oft run --robot NAME`` runs
    (two-link: T1, recommended gains; any other arm: the home trajectory with margin-sized
    gains), θ̂(0) = 0.8 θ."""
    from ..experiments.run_spec import RunSpec, build_run

    built = build_run(RunSpec(robot=name, duration=duration))
    reg = built.regressor
    note = (f"{type(reg).__name__} (p = {reg.num_parameters}), trajectory "
            f"{built.trajectory.name}, the gains of `oft run --robot {name}`")
    return Setup(built.robot, reg, built.controller, note)


def _median(xs):
    return float(statistics.median(xs))


def aba_cost_us(robot: Robot, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
                calls: int = 20000) -> float:
    """µs of one ``pin.aba`` call from Python on the given states (cycled)."""
    model, data, aba, world = robot.model, robot.data, pin.aba, pin.Convention.WORLD
    idx = np.arange(calls) % len(q)
    qs, vs, ts = q[idx], v[idx], tau[idx]
    start = time.perf_counter()
    for i in range(calls):
        aba(model, data, qs[i], vs[i], ts[i], world)
    return (time.perf_counter() - start) / calls * 1e6


def numpy_evaluate_cost_us(setup: Setup, calls: int = 4000) -> float:
    """µs of one numpy ``AdaptiveOFT.evaluate`` (the generic backend's controller call)."""
    c = setup.controller
    ref = c.reference(np.linspace(0, 1, 101))
    rows = [ref.row(i) for i in range(101)]
    z = c.initial_state(rows[0], ref.q[0])
    start = time.perf_counter()
    for i in range(calls):
        c.evaluate(rows[i % 101], ref.q[i % 101], z)
    return (time.perf_counter() - start) / calls * 1e6


def bench_single(setup: Setup, duration: float, dt: float, reps: int,
                 numpy_duration: float) -> dict:
    """Timing of one robot: medians over `reps` runs of `duration` s."""
    robot, c = setup.robot, setup.controller
    opts = SimulationOptions(duration=duration, dt=dt, backend="auto")
    simulate(robot, c, replace(opts, duration=min(duration, 10 * dt)))       # compile / load
    walls, loops, refs, cpus = [], [], [], []
    result = None
    for _ in range(reps):
        c.regressor.forget_trajectory()          # each repetition pays the Y_d, Ẏ_d precompute
        t0, c0 = time.perf_counter(), time.process_time()
        result = simulate(robot, c, opts)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
        loops.append(result.wall_time_s)
    if result is None:
        raise ConfigError(f"oft bench: {reps} repetitions; at least 1 is needed (--reps)")
    c.regressor.forget_trajectory()
    t0 = time.perf_counter()
    make_plan(robot, c, opts.validated(robot.nv))
    refs.append(time.perf_counter() - t0)
    steps = opts.num_steps
    evals = 4 * steps
    aba_us = aba_cost_us(robot, result.q, result.v, result.tau_applied)
    loop = _median(loops)
    kernel_us = loop / evals * 1e6 - aba_us
    t0 = time.perf_counter()
    npres = simulate(robot, c, SimulationOptions(duration=numpy_duration, dt=dt, backend="numpy"))
    numpy_wall = (time.perf_counter() - t0) * duration / numpy_duration
    m = result.metrics()
    return {
        "robot": robot.name, "n": robot.nv, "p": c.regressor.num_parameters,
        "backend": result.config["simulation"]["backend"], "setup": setup.note,
        "duration_s": duration, "dt_s": dt, "reps": reps,
        "wall_s": _median(walls), "cpu_s": _median(cpus), "loop_s": loop,
        "reference_s": _median(refs),
        "rtf": duration / _median(walls), "rtf_loop": duration / loop,
        "us_per_eval": loop / evals * 1e6, "aba_us": aba_us,
        "aba_share": aba_us * evals / 1e6 / loop, "kernel_us": kernel_us,
        "numpy_evaluate_us": numpy_evaluate_cost_us(setup),
        "numpy_backend_wall_s": numpy_wall, "numpy_backend_loop_us_per_eval":
            npres.wall_time_s / (4 * round(numpy_duration / dt)) * 1e6,
        FINAL_ERROR.key: m[FINAL_ERROR.key], STATUS.key: m[STATUS.key],
        SATURATED_FRACTION.key: m[SATURATED_FRACTION.key],
    }


def bench_batch(size: int, duration: float, threads: int, dt: float = 1e-3,
                workers: int = 1, robot_name: str = "two_link") -> dict:
    """Throughput of `size` runs of one arm (θ̂(0), q0 offset and Γ differ), streaming metrics.

    `workers` processes share the members, each with `threads` ABA threads."""
    setup = make_setup(robot_name)
    robot, reg, c0 = setup.robot, setup.regressor, setup.controller
    theta = reg.true_parameters(robot)
    rng = np.random.default_rng(0)
    ctrls = [AdaptiveOFT(reg, c0.trajectory, c0.gains.scaled(adaptation_gain=rng.uniform(0.5, 1.5)),
                         rng.uniform(0.6, 1.0, theta.size) * theta) for _ in range(size)]
    n = robot.nv
    opts = [SimulationOptions(duration=duration, dt=dt,
                              q0_offset=tuple(rng.uniform(-0.02, 0.02, n))) for _ in range(size)]
    simulate_batch(robot, ctrls[:2], [replace(o, duration=10 * dt) for o in opts[:2]],
                   threads=threads)                                  # compile / load
    import resource
    children0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0, c0_cpu = time.perf_counter(), time.process_time()
    batch = simulate_batch(robot, ctrls, opts, threads=threads, keep_log=False, workers=workers)
    wall = time.perf_counter() - t0
    children1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    worker_cpu = (children1.ru_utime + children1.ru_stime
                  - children0.ru_utime - children0.ru_stime)
    final = batch.column(FINAL_ERROR.key)
    return {"robot": robot_name, "size": size, "duration_s": duration, "threads": threads,
            "workers": workers,
            "wall_s": wall,
            "cpu_s": time.process_time() - c0_cpu, "worker_cpu_s": worker_cpu,
            "loop_s": batch.wall_time_s,
            "backend": batch.backend, "runs_per_s": size / wall,
            "simulated_s_per_wall_s": size * duration / wall,
            "projected_1000x20s_s": wall * (1000 / size) * (20.0 / duration),
            "ok": batch.status.count("ok"), "median_final_error_rad": float(np.nanmedian(final))}
