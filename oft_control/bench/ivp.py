"""The reference the speed is compared with: the same closed loop by ``scipy.integrate.solve_ivp``
(RK45) on the closed-form two-link model, with the error of both against RK4 at dt/4."""

from __future__ import annotations

import time

import numpy as np

from ..results.metrics import FINAL_ERROR
from ..simulation import SimulationOptions, simulate
from .single import make_setup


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
