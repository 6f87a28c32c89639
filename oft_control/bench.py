"""The speed benchmark behind ``oft bench`` and ``scripts/bench.py`` (issue 6).

For `two_link`, `ur5` and `panda` with the adaptive OFT at a 1 ms RK4 step it measures the
wall time of a 20 s run (median of several repetitions), the real-time factor, µs per
controller + plant evaluation and where that time goes; the batched throughput; and the ratio
against a straightforward ``scipy.integrate.solve_ivp`` (RK45, rtol 1e-7) implementation of the
same closed loop on the closed-form two-link model, with the error between the two.

Nothing here is imported by the library core; times are printed, never asserted.
"""

from __future__ import annotations

import json
import os
import statistics
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pinocchio as pin

from .errors import ConfigError
from .simulation import simulate_batch
from .controllers import AdaptiveOFT
from .regressor.base import Regressor
from .model.robot import Robot
from .results.metrics import FINAL_ERROR, SATURATED_FRACTION, STATUS
from .simulation import SimulationOptions, simulate
from .simulation.plan import make_plan

ROBOTS = ("two_link", "ur5", "panda")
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
    from .experiments.run_spec import RunSpec, build_run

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


COMMAND_STAGES = ("build", "simulation", "saving")
"""The stages ``oft run`` prints in its "wall time" line (s), in order."""


def bench_command(robot: str, duration: float, reps: int, plant: str | None = None) -> dict:
    """The whole command a user waits for: ``oft run --robot ROBOT --no-plots`` (``--plant
    PLANT --sample-rate 1000`` if given: the plant rows' 1 kHz) in a fresh process, `reps` times; medians of the process's wall time
    and CPU time (user + sys, s) and of the stages it prints, with ``startup_s`` = process
    wall − the printed wall (interpreter start, imports, exit)."""
    import re
    import resource
    import subprocess
    import sys
    import tempfile

    line = re.compile(r"wall time\s+([\d.]+) s for .*\(build ([\d.]+), simulation ([\d.]+), "
                      r"saving ([\d.]+) s\)")
    walls, cpus, rows = [], [], []
    with tempfile.TemporaryDirectory(prefix="oft-bench-") as tmp:
        for k in range(reps):
            argv = [sys.executable, "-m", "oft_control.cli", "run", "--robot", robot,
                    "--duration", f"{duration:g}", "--no-plots", "--out", f"{tmp}/run{k}"]
            argv += ["--plant", plant, "--sample-rate", "1000"] if plant else []
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            proc = subprocess.run(argv, capture_output=True, text=True, cwd=tmp)
            walls.append(time.perf_counter() - t0)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpus.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
            found = line.search(proc.stdout)
            if proc.returncode not in (0, 1) or found is None:
                raise ConfigError(f"oft bench: {' '.join(argv[2:])} failed (exit "
                                  f"{proc.returncode}): {proc.stderr.strip()[-300:]}")
            rows.append([float(x) for x in found.groups()])
    printed = [_median([r[0] for r in rows])] + [_median([r[i] for r in rows]) for i in (1, 2, 3)]
    wall = _median(walls)
    return {"command": f"oft run --robot {robot} --no-plots" + (
                f" --plant {plant} --sample-rate 1000" if plant else ""),
            "command_wall_s": wall, "command_cpu_s": _median(cpus), "command_rtf": duration / wall,
            "startup_s": _median([w - r[0] for w, r in zip(walls, rows)]),
            **{f"{name}_s": v for name, v in zip(COMMAND_STAGES, printed[1:])}}


def two_link_closed_form(theta: np.ndarray, g: float = 9.81):
    """(M, C·v + g) of docs/theory.md §1 for θ (the plant of the solve_ivp reference)."""
    t1, t2, t3, t4, t5 = theta

    def dynamics(q, v):
        c2, s2 = np.cos(q[1]), np.sin(q[1])
        c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
        m = np.array([[t1 + t3 + 2 * t2 * c2, t1 + t2 * c2], [t1 + t2 * c2, t1]])
        h = -t2 * s2
        cv = np.array([h * v[1] * v[0] + h * (v[0] + v[1]) * v[1], -h * v[0] * v[0]])
        grav = np.array([t4 * g * c1 + t5 * g * c12, t5 * g * c12])
        return m, cv + grav
    return dynamics


def bench_solve_ivp(duration: float, dt: float = 1e-3, rtol: float = 1e-7,
                    atol: float = 1e-9) -> dict:
    """The same closed loop with solve_ivp (RK45) on the closed-form two-link model.

    The reference implementation evaluates the trajectory, Y_d, Ẏ_d and the controller at
    every right-hand-side call (it cannot precompute on a grid). Accuracy is judged against
    our RK4 at dt/4 (error of RK4 ∝ dt⁴, so that run is ≈ 256× more accurate).
    """
    from scipy.integrate import solve_ivp
    setup = make_setup("two_link")
    robot, c = setup.robot, setup.controller
    theta = setup.regressor.true_parameters(robot)
    dyn = two_link_closed_form(theta)
    lim = robot.effort_limit
    n = 2
    ref0 = c.reference(0.0)
    q0 = ref0.q.copy()
    x0 = np.concatenate([q0, np.zeros(n), c.initial_state(ref0, q0)])
    evals = [0]

    def rhs(t, x):
        evals[0] += 1
        q, v, z = x[:n], x[n:2 * n], x[2 * n:]
        tau, zd = c.evaluate(c.reference(t), q, z)
        m, rest = dyn(q, v)
        a = np.linalg.solve(m, np.clip(tau, -lim, lim) - rest)
        return np.concatenate([v, a, zd])

    steps = int(round(duration / dt))
    t_eval = np.linspace(0.0, duration, steps + 1)
    t0 = time.perf_counter()
    sol = solve_ivp(rhs, (0.0, duration), x0, method="RK45", rtol=rtol, atol=atol, t_eval=t_eval)
    ivp_wall = time.perf_counter() - t0
    ours_opts = SimulationOptions(duration=duration, dt=dt)
    t0 = time.perf_counter()
    ours = simulate(robot, c, ours_opts)
    ours_wall = time.perf_counter() - t0
    fine = simulate(robot, c, SimulationOptions(duration=duration, dt=dt / 4, log_every=4))
    q_ivp = sol.y[:n].T
    return {
        "duration_s": duration, "rtol": rtol, "atol": atol, "ivp_wall_s": ivp_wall,
        "ivp_rhs_evaluations": evals[0], "ivp_us_per_rhs": ivp_wall / evals[0] * 1e6,
        "ours_wall_s": ours_wall, "ratio": ivp_wall / ours_wall,
        "max_q_difference_rad": float(np.abs(q_ivp - ours.q).max()),
        "ours_error_rad": float(np.abs(ours.q - fine.q).max()),
        "ivp_error_rad": float(np.abs(q_ivp - fine.q).max()),
        "ivp_final_error_metric_rad": float(np.abs(sol.y[:n].T - ours.q_desired)[
            t_eval >= duration - 2].max()),
        "ours_final_error_metric_rad": ours.metrics()[FINAL_ERROR.key],
    }


def _command_cells(c: dict | None) -> str:
    """The two whole-command cells of a bench row ("–" when not measured)."""
    if not c:
        return "– | –"
    return (f"{c['command_wall_s']:.2f}, {c['command_cpu_s']:.2f}, {c['command_rtf']:.3g}× | "
            f"{c['startup_s']:.2f}, {c['build_s']:.2f}, {c['simulation_s']:.2f}, "
            f"{c['saving_s']:.2f}")


def format_report(rows: list[dict], batch: dict | None, ivp: dict | None, load: str) -> str:
    """The benchmark table as Markdown."""
    out = [f"machine: {os.cpu_count()} CPUs, load average at start {load}", ""]
    dur = rows[0]["duration_s"] if rows else 20.0
    out.append(f"| robot | n | p | backend | wall {dur:g} s run (s) | real-time factor | loop only (s) "
               "| µs / eval | ABA µs/call (share) | kernel µs/eval | Y_d, Ẏ_d precompute (s) "
               "| numpy backend: wall (s), evaluate() µs | final error (rad) "
               "| whole `oft run --no-plots`: wall (s), CPU (s), real-time factor "
               "| its stages: start-up + imports, build, simulation, saving (s) |")
    out.append("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        out.append(
            f"| {r['robot']} | {r['n']} | {r['p']} | {r['backend']} | {r['wall_s']:.3f} | "
            f"{r['rtf']:.0f}× | {r['loop_s']:.3f} ({r['rtf_loop']:.0f}×) | {r['us_per_eval']:.2f} | "
            f"{r['aba_us']:.2f} ({100 * r['aba_share']:.0f} %) | {r['kernel_us']:.2f} | "
            f"{r['reference_s']:.3f} | {r['numpy_backend_wall_s']:.2f}, "
            f"{r['numpy_evaluate_us']:.1f} | {r[FINAL_ERROR.key]:.2e} | "
            f"{_command_cells(r.get('whole_command'))} |")
    if batch:
        out += ["", f"batched: {batch['size']} {batch['robot']} runs × {batch['duration_s']:g} s "
                    f"({batch['backend']}, {batch['workers']} process(es) × {batch['threads']} ABA "
                    f"thread(s)): {batch['wall_s']:.1f} s wall "
                    f"(CPU: main {batch['cpu_s']:.1f} s + workers {batch['worker_cpu_s']:.1f} s), {batch['runs_per_s']:.1f} runs/s, "
                    f"{batch['simulated_s_per_wall_s']:.0f} simulated s per wall s; "
                    f"1000 × 20 s projected {batch['projected_1000x20s_s']:.0f} s (linear; worker start-up "
                    f"≈ 1–2 s makes small batches over-estimate it); "
                    f"{batch['ok']} ok, median final error {batch['median_final_error_rad']:.2e} rad"]
    if ivp:
        out += ["", f"solve_ivp reference (RK45, rtol {ivp['rtol']:g}, atol {ivp['atol']:g}, "
                    f"closed-form two-link model, {ivp['duration_s']:g} s): {ivp['ivp_wall_s']:.2f} s "
                    f"({ivp['ivp_rhs_evaluations']} RHS calls, {ivp['ivp_us_per_rhs']:.0f} µs each) vs "
                    f"ours {ivp['ours_wall_s']:.3f} s → **{ivp['ratio']:.0f}× faster**; "
                    f"max |q_ivp − q_ours| = {ivp['max_q_difference_rad']:.1e} rad; error against RK4 "
                    f"at dt/4: ours {ivp['ours_error_rad']:.1e} rad, solve_ivp {ivp['ivp_error_rad']:.1e} rad"]
    return "\n".join(out)


def run_bench(robots=ROBOTS, duration: float = 20.0, dt: float = 1e-3, reps: int = 3,
              batch_size: int = 1000, batch_duration: float = 20.0, threads: int | None = None,
              ivp: bool = True, numpy_duration: float = 2.0, log=print,
              workers: int | None = None, ivp_duration: float | None = None,
              plants: bool = True, batch_robot: str = "two_link",
              online_ticks: int = 100_000, command: bool = True) -> dict:
    """Run the benchmark; returns every figure (and prints progress through `log`); with
    `command`, also the whole ``oft run`` commands (`bench_command`)."""
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    rows = []
    for name in robots:
        log(f"[bench] {name}: building …")
        setup = make_setup(name, duration)
        log(f"[bench] {name}: {reps} × {duration:g} s …")
        rows.append(bench_single(setup, duration, dt, reps, min(numpy_duration, duration)))
        if command:
            log(f"[bench] {name}: {reps} × the whole `oft run --robot {name} --no-plots` …")
            rows[-1]["whole_command"] = bench_command(name, duration, reps)
    batch = None
    if batch_size:
        log(f"[bench] batch of {batch_size} {batch_robot} runs × {batch_duration:g} s …")
        workers = workers or os.cpu_count() or 1
        batch = bench_batch(batch_size, batch_duration, threads or 1, dt, workers, batch_robot)
    ivp_row = None
    if ivp:
        log("[bench] solve_ivp reference …")
        ivp_row = bench_solve_ivp(ivp_duration or duration, dt)
    plant_rows = None
    if plants:
        log("[bench] plants: friction on the Pinocchio plant, the MuJoCo plant …")
        plant_rows = bench_plants(robots, duration, reps, command)
    online_rows = None
    if online_ticks:
        log(f"[bench] OnlineController.step latency, {online_ticks} ticks per row …")
        online_rows = bench_online(robots, online_ticks)
    report = format_report(rows, batch, ivp_row, load)
    if plant_rows:
        report += "\n\nplants (compiled loop; friction: viscous 0.1 N·m·s/rad + Coulomb 0.5 N·m " \
                  "per joint, ε = 0.01 rad/s):\n\n" + format_plants(plant_rows)
    if online_rows:
        report += "\n\n" + format_online(online_rows)
    return {"rows": rows, "batch": batch, "solve_ivp": ivp_row, "plants": plant_rows,
            "online": online_rows, "load_average": load, "report": report}


BENCH_FORMAT = "oft_control.bench"
"""The ``format`` value of the JSON file ``oft bench --json`` writes."""


def check_json_target(path) -> Path:
    """`path` if ``oft bench --json`` may write there, else `ConfigError`: a new file in an
    existing, writable folder, or a bench file oft wrote and nobody edited (its bytes match the
    SHA-256 stamped in it, `results.stamp`). Anything else is the user's and is refused."""
    from .results import atomic
    from .results.stamp import is_unedited

    path = atomic.check_name(Path(path), ConfigError)
    if path.is_dir() or not path.parent.is_dir():
        raise ConfigError(f"--json {str(path)!r}: expected a file name in an existing folder",
                          value=str(path))
    if (path.exists() or path.is_symlink()) and not is_unedited(path):
        raise ConfigError(f"--json {str(path)!r} exists and is not a bench file oft_control "
                          f"wrote (or it was edited since); refusing to overwrite it: give a "
                          f"new file name or move that file away", value=str(path))
    atomic.probe_writable(path.parent, ConfigError, needed_for=path)
    return path


def save_json(figures: dict, path) -> None:
    """Write the figures as JSON (atomically, stamped with the file's SHA-256 so that a later
    ``--json`` onto it knows it is oft's own, unedited file; see `check_json_target`)."""
    from .results import atomic
    from .results.stamp import placeholder_text, stamp

    path = check_json_target(path)
    document = {"format": BENCH_FORMAT, "digest": placeholder_text(), **figures}
    data = stamp((json.dumps(document, indent=2) + "\n").encode("utf-8"))
    atomic.write_file(path, data, ConfigError)


def bench_plants(robots=("two_link", "ur5", "panda"), duration: float = 20.0,
                 reps: int = 3, command: bool = False) -> list[dict]:
    """Plant rows: per arm, the compiled loop's wall time without and with joint friction on
    the Pinocchio plant (medians of `reps`), and the MuJoCo plant's loop at 1 kHz."""
    from .experiments.run_spec import RunSpec, build_run
    from .model.friction import JointFriction
    from .simulation import PinocchioPlant, SensorModel
    from .simulation.loop_mujoco import simulate_mujoco

    rows = []
    for name in robots:
        built = build_run(RunSpec(robot=name, duration=duration))
        n = built.robot.nv
        friction = JointFriction("viscous+coulomb", viscous=[0.1] * n, coulomb=[0.5] * n,
                                 smoothing=0.01)
        times = {}
        for label, plant in (("rigid", built.robot),
                             ("friction", PinocchioPlant(built.robot, friction=friction))):
            simulate(plant, built.controller, replace(built.options, duration=0.01))
            times[label] = _median([simulate(plant, built.controller, built.options).wall_time_s
                                    for _ in range(reps)])
        sampled = replace(built.options, sensor=SensorModel(sample_rate_hz=1000.0))
        simulate_mujoco(built.robot, built.controller, replace(sampled, duration=0.01))
        mj = _median([simulate_mujoco(built.robot, built.controller, sampled).wall_time_s
                      for _ in range(reps)])
        rows.append({"robot": name, "rigid_loop_s": times["rigid"],
                     "friction_loop_s": times["friction"],
                     "friction_cost": times["friction"] / times["rigid"] - 1.0,
                     "mujoco_loop_s": mj, "mujoco_rtf": duration / mj, "duration_s": duration,
                     "mujoco_command": bench_command(name, duration, reps, _mujoco_engine())
                     if command else None})
    return rows


def _mujoco_engine() -> str:
    """The ``--plant`` name of the engine `simulation.mujoco_plant` builds (from the registry)."""
    from .model.engines import ENGINES
    from .simulation import mujoco_plant

    return next(e.name for e in ENGINES.values()
                if e.factory and e.factory.split(":")[0] == mujoco_plant.__name__)


def format_plants(rows: list[dict]) -> str:
    """The plant rows as Markdown."""
    out = ["| robot | loop, rigid Pinocchio plant (s) | loop, with friction (s) | friction cost "
           "| loop, MuJoCo plant at 1 kHz (s) | MuJoCo real-time factor "
           "| whole `oft run --plant mujoco --sample-rate 1000 --no-plots`: wall (s), CPU (s), "
           "real-time factor "
           "| its stages: start-up + imports, build, simulation, saving (s) |",
           "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['robot']} | {r['rigid_loop_s']:.3f} | {r['friction_loop_s']:.3f} | "
                   f"{100 * r['friction_cost']:+.0f} % | {r['mujoco_loop_s']:.3f} | "
                   f"{r['mujoco_rtf']:.0f}× | {_command_cells(r.get('mujoco_command'))} |")
    return "\n".join(out)


ONLINE_MODES = ("online", "online + prepare()", "precomputed")
"""Rows of `bench_online`: the reference evaluated inside `step`, evaluated by `prepare()`
after τ is sent (timed apart), and read from a table built beforehand."""


def bench_online(robots=ROBOTS, ticks: int = 100_000, pass_s: float = 10.0) -> list[dict]:
    """Latency of `OnlineController.step` (reading → sat(τ)) per arm and reference mode:
    median, p99 and max over `ticks` ticks at 1 kHz (65536-count encoder), in passes of
    `pass_s` s (reset between passes; the precomputed table covers one pass). The readings
    are q_d(t_j) + 1 mrad: no plant runs inside the timed loop. Also the compiled law alone
    (`kernels._sample_step`) and `prepare()` (the reference of one tick)."""
    from .experiments.online import OnlineController
    from .experiments.run_spec import RunSpec
    from .simulation import SensorModel

    sensor = SensorModel(sample_rate_hz=1000.0, encoder_counts_per_rev=65536)
    per_pass = int(round(pass_s * 1000))
    rows = []
    for name in robots:
        spec = RunSpec(robot=name, duration=pass_s, sensor=sensor)
        for mode in ONLINE_MODES:
            c = OnlineController.from_spec(
                spec, reference="precomputed" if mode == "precomputed" else "online")
            readings = c.trajectory.evaluate(np.arange(per_pass) * 1e-3).q + 1e-3
            prepare = mode == "online + prepare()"
            lat, prep = _online_ticks(c, readings, ticks, prepare)
            rows.append({"robot": name, "n": c.n, "p": c.p, "mode": mode, "ticks": int(lat.size),
                         "median_us": float(np.median(lat)),
                         "p99_us": float(np.percentile(lat, 99)), "max_us": float(lat.max()),
                         "prepare_median_us": float(np.median(prep)) if prepare else None,
                         "prepare_p99_us": float(np.percentile(prep, 99)) if prepare else None,
                         "law_us": _law_cost_us(c, readings[0])})
    return rows


def _online_ticks(c, readings: np.ndarray, ticks: int, prepare: bool):
    """(step latencies, prepare() times) in µs over `ticks` ticks."""
    lat = np.empty(ticks)
    prep = np.empty(ticks if prepare else 0)
    clock, step, per_pass = time.perf_counter_ns, c.step, len(readings)
    i = 0
    while i < ticks:
        c.reset(0.0, readings[0])
        for j in range(min(per_pass, ticks - i)):
            q, t = readings[j], j * 1e-3
            a = clock()
            step(t, q)
            b = clock()
            lat[i] = b - a
            if prepare:
                c.prepare()
                prep[i] = clock() - b
            i += 1
    return lat / 1e3, prep / 1e3


def _law_cost_us(c, q: np.ndarray, calls: int = 20000) -> float:
    """Median µs of the compiled per-sample law alone (`kernels._sample_step`, one call)."""
    snap = c.snapshot()
    c.reset(0.0, q)
    c.step(0.0, q)
    fn, ci, f, ob, oo = c._step, c._ci, c._f, c._ob, c._oo
    clock = time.perf_counter_ns
    times = np.empty(calls)
    for j in range(calls):
        a = clock()
        fn(ci, f, 1, j, 0, q, ob, oo)
        times[j] = clock() - a
    c.restore(snap)
    return float(np.median(times)) / 1e3


def format_online(rows: list[dict]) -> str:
    """The online rows as Markdown."""
    out = ["OnlineController.step latency, reading → sat(τ), 1 kHz (µs; `prepare()` timed "
           "apart):", "",
           "| robot | n | p | reference | ticks | median | p99 | max | prepare() median, p99 "
           "| compiled law alone |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        prep = (f"{r['prepare_median_us']:.1f}, {r['prepare_p99_us']:.1f}"
                if r["prepare_median_us"] is not None else "–")
        out.append(f"| {r['robot']} | {r['n']} | {r['p']} | {r['mode']} | {r['ticks']} | "
                   f"{r['median_us']:.1f} | {r['p99_us']:.1f} | {r['max_us']:.0f} | {prep} | "
                   f"{r['law_us']:.1f} |")
    return "\n".join(out)
