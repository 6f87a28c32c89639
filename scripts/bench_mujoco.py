#!/usr/bin/env python3
"""Real-time factor of the closed loop on the MuJoCo plant (`oft_control.simulation.loop_mujoco`).

Wall-clock figures depend on the machine's load; the CPU-time figures (simulated time / CPU
time of this process) much less so. For each arm (default UR5 and Panda: AdaptiveOFT,
margin-sized gains, home trajectory, sampled at 1 kHz, MuJoCo RK4 at dt = 1 ms) it prints
the real-time factor (simulated time / wall or CPU time) of

* ``simulate_mujoco end to end``: planning (reference and Y_d, Ẏ_d on the grid), compiling
  the MuJoCo model, the loop and the result;
* ``loop, numpy controller``: the loop alone (`MujocoLoop`), 4 `evaluate` calls per
  step: τ and ż at the sample, ż at the three z-stages of RK4;
* ``loop, free controller``: the same loop with a controller that costs nothing (``ctrl``
  returns τ = 0 and ż = 0): the bound of the loop + plant, i.e. what a compiled controller
  could approach;
* ``mj_step alone``: `MujocoPlant.step` with a constant torque (the plant's own bound);
* ``evaluate alone``: the numpy controller call, µs per call.

    python scripts/bench_mujoco.py                    # UR5 and Panda, 20 s each
    python scripts/bench_mujoco.py --duration 5 --robots ur5
    python scripts/bench_mujoco.py --accuracy         # the two engines' agreement instead

``--accuracy`` prints max |mj_inverse − pin.rnea| (N·m) over 100 random states with random
armature on two_link, UR5 and Panda, and max |q_pinocchio − q_mujoco| (rad) of the
frictionless AdaptiveOFT loop at 1 kHz (two_link T1 20 s, UR5 5 s, Panda 3 s).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import replace

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import numpy as np  # noqa: E402

from oft_control.model.catalog import load_robot  # noqa: E402
from oft_control.experiments.run_spec import RunSpec, build_run  # noqa: E402
from oft_control.simulation import SensorModel, simulate  # noqa: E402
from oft_control.simulation.plan import initial_conditions, make_plan, new_raw  # noqa: E402
from oft_control.simulation.run import (controller_function,  # noqa: E402
                                        post_sample_function, reference_rows)
from oft_control.simulation.loop_mujoco import MujocoLoop, simulate_mujoco  # noqa: E402
from oft_control.simulation.loop_numpy import State  # noqa: E402
from oft_control.simulation.mujoco_plant import MujocoPlant  # noqa: E402


def timed(call) -> tuple[float, float, object]:
    """(wall s, CPU s of this process, value) of call()."""
    wall, cpu = time.perf_counter(), time.process_time()
    value = call()
    return time.perf_counter() - wall, time.process_time() - cpu, value


def bench(robot: str, duration: float) -> dict[str, tuple[float, float]]:
    """(wall, CPU) real-time factors — or µs per call — of one arm; see the module docstring."""
    built = build_run(RunSpec(robot=robot, duration=duration,
                              sensor=SensorModel(sample_rate_hz=1000.0)))
    out: dict[str, tuple[float, float]] = {}
    wall, cpu, result = timed(lambda: simulate_mujoco(built.robot, built.controller,
                                                      built.options))
    if result.status != "ok":
        raise SystemExit(f"{robot}: the run diverged: {result.message}")
    out["simulate_mujoco end to end"] = (duration / wall, duration / cpu)

    plan = make_plan(built.robot, built.controller, built.options)
    rows = reference_rows(plan.ref)
    ctrl = controller_function(built.controller, rows)
    post = post_sample_function(built.controller, rows)
    plant = MujocoPlant(built.robot, plan.h)
    q, v, z = initial_conditions(plan, [built.controller], [built.options])

    def loop(call, plan):
        return MujocoLoop(plan, call, plant, new_raw(plan, 1), post_sample=post).run(
            State(q[0], v[0], z[0]))
    wall, cpu, _ = timed(lambda: loop(ctrl, plan))
    out["loop, numpy controller"] = (duration / wall, duration / cpu)

    n, nz = built.robot.nv, built.controller.state_size
    tau, zdot = np.zeros(n), np.zeros(nz)
    # τ = 0: the arm swings freely, far from q_d, so the error bound is lifted for this run
    wall, cpu, free = timed(lambda: loop(lambda i, qm, vm, zz: (tau, zdot),
                                         replace(plan, error_bound=1e300)))
    if free.status[0] != 0:
        raise SystemExit(f"{robot}: the free-controller run stopped at step {free.last_step[0]}")
    out["loop, free controller"] = (duration / wall, duration / cpu)

    plant.reset(built.robot.home_posture(), np.zeros(n))
    hold = plant.inverse_dynamics(built.robot.home_posture(), np.zeros(n), np.zeros(n))

    def run_plant():
        for _ in range(plan.steps):
            plant.step(hold)
    wall, cpu, _ = timed(run_plant)
    out["mj_step alone"] = (duration / wall, duration / cpu)

    q_meas = plan.ref.q[0].copy()
    z0 = built.controller.initial_state(rows[0], q_meas)
    calls = min(len(rows), 4000)

    def run_controller():
        for i in range(calls):
            ctrl(i, q_meas, q_meas, z0)
    wall, cpu, _ = timed(run_controller)
    out["evaluate alone, µs/call"] = (wall / calls * 1e6, cpu / calls * 1e6)
    return out


def accuracy() -> None:
    """Print the agreement figures of ``--accuracy`` (see the module docstring)."""
    rng = np.random.default_rng(20061213)
    for name in ("two_link", "ur5", "panda"):
        robot = load_robot(name)
        model = robot.model.copy()
        model.armature = rng.uniform(0.01, 0.5, robot.nv)
        robot = robot._replace(model=model)
        plant = MujocoPlant(robot, 1e-3)
        worst = max(np.abs(plant.inverse_dynamics(q, v, a) - robot.inverse_dynamics(q, v, a)).max()
                    for q, v, a in ((rng.uniform(-np.pi, np.pi, robot.nv),
                                     rng.uniform(-3, 3, robot.nv),
                                     rng.uniform(-10, 10, robot.nv)) for _ in range(100)))
        print(f"{name}: max |mj_inverse − rnea| = {worst:.2g} N·m (100 random states)")
    for name, duration in (("two_link", 20.0), ("ur5", 5.0), ("panda", 3.0)):
        built = build_run(RunSpec(robot=name, duration=duration,
                                  sensor=SensorModel(sample_rate_hz=1000.0)))
        options = replace(built.options, backend="numpy")
        pin_result = simulate(built.robot, built.controller, options)
        mj_result = simulate_mujoco(built.robot, built.controller, options)
        print(f"{name}, {duration:g} s: max |q_pinocchio − q_mujoco| = "
              f"{np.abs(pin_result.q - mj_result.q).max():.2g} rad, max |Δτ_applied| = "
              f"{np.abs(pin_result.tau_applied - mj_result.tau_applied).max():.2g} N·m "
              f"({pin_result.status}/{mj_result.status})")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robots", default="ur5,panda", help="comma-separated arm names")
    parser.add_argument("--duration", type=float, default=20.0, help="simulated time, s")
    parser.add_argument("--accuracy", action="store_true",
                        help="print the two engines' agreement instead of speed")
    args = parser.parse_args(argv)
    if args.accuracy:
        accuracy()
        return 0
    print(f"MuJoCo closed loop, 1 kHz, dt = 1 ms, {args.duration:g} s simulated; "
          f"real-time factor = simulated time / (wall | CPU) time of this process "
          f"(os.cpu_count() = {os.cpu_count()}, load average {os.getloadavg()[0]:.1f})")
    for robot in args.robots.split(","):
        figures = bench(robot.strip(), args.duration)
        print(f"{robot + ':':30s} {'wall':>8s} {'CPU':>8s}")
        for name, (wall, cpu) in figures.items():
            unit = "µs" if "µs" in name else "× real time"
            print(f"  {name:28s} {wall:8.1f} {cpu:8.1f}  {unit}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
