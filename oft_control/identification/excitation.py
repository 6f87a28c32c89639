"""Exciting trajectories: a finite Fourier series (`FourierTrajectory`, at rest at t = 0)
whose coefficients minimise the condition number of the identification regressor stacked
along one period, within the joint position, velocity and torque limits.

Objective: log cond(W), W = Y(q_d, q̇_d, q̈_d) of the `IdentificationModel` (base
parameters + friction columns) stacked on `points` instants of one period. Constraints on
the same instants, per joint: q_d within [lower + margin, upper − margin], |q̇_d| ≤
`velocity_fraction` × the URDF's velocity limit, |τ_d| ≤ `torque_fraction` × the effort limit
(τ_d by RNEA of the catalogue model: the margin leaves room for friction and feedback).
Solver: `scipy.optimize.minimize` (SLSQP, forward-difference gradients with a step of 1e-4
rad/s: the default 1.5e-8 drowns the gradient of log cond in rounding and SLSQP stalls) from
a random feasible start (coefficients drawn from N(0, 1) and scaled to the largest factor
that keeps the constraints), the best of `starts` starts; an answer that ends slightly
outside the constraints is scaled back inside the same way.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..model.robot import Robot
from .fourier import FourierTrajectory
from .model import IdentificationModel

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ExcitationDesign:
    """The designed trajectory, its condition number, the `home` trajectory's (same model,
    same duration and grid density) and the solver's account."""

    trajectory: FourierTrajectory
    condition_number: float
    home_condition_number: float
    constraint_margin: float
    iterations: int
    message: str


def regressor_condition(model: IdentificationModel, trajectory, t) -> float:
    """cond(W) of the model's regressor stacked on the desired trajectory at times t (s)."""
    s = trajectory.evaluate(np.asarray(t, float))
    w = model.matrix(s.q, s.qd, s.qdd).reshape(-1, model.num_parameters)
    return float(np.linalg.cond(w))


def design_excitation(robot: Robot, model: IdentificationModel | None = None,
                      period: float = 10.0, harmonics: int = 5, points: int = 60,
                      margin: float = 0.1, velocity_fraction: float = 0.8,
                      torque_fraction: float = 0.8, starts: int = 1, max_iterations: int = 60,
                      seed: int = 0, duration: float = 20.0) -> ExcitationDesign:
    """An exciting Fourier trajectory for `robot` (module docstring).

    Args:
        robot: the arm (limits, home posture as q(0)).
        model: the regressor whose condition number is minimised (default: base parameters
            + viscous + Coulomb columns).
        period: 2π/ω_f, s.  harmonics: H ≥ 2.  points: instants per period.
        margin: distance kept from the position limits, rad.
        velocity_fraction, torque_fraction: fractions of the URDF's limits allowed.
        starts: random starts (the best is kept).  max_iterations: SLSQP iterations per start.
        seed: seed of the starts.  duration: of the `home` trajectory compared against, s.
    """
    if harmonics < 2 or period <= 0 or points < 10:
        raise ConfigError(f"excitation: harmonics = {harmonics} (needs ≥ 2), period = {period} s "
                          f"(> 0), points = {points} (≥ 10)")
    model = model or IdentificationModel(robot)
    n = robot.nv
    lower, upper = (np.asarray(x, float) for x in robot.position_limits)
    lo = np.where(np.abs(lower) < 1e3, lower, -np.pi) + margin
    hi = np.where(np.abs(upper) < 1e3, upper, np.pi) - margin
    if np.any(hi <= lo):
        raise ConfigError(f"excitation: joints {np.flatnonzero(hi <= lo).tolist()} have no room "
                          f"inside their limits with a margin of {margin} rad")
    q0 = np.clip(robot.home_posture(), lo + 0.05 * (hi - lo), hi - 0.05 * (hi - lo))
    v_max = velocity_fraction * np.asarray(robot.model.velocityLimit, float)
    tau_max = torque_fraction * robot.effort_limit
    omega = 2 * np.pi / period
    t = np.arange(points) * period / points
    size = n * (harmonics - 1)

    def trajectory(x) -> FourierTrajectory:
        return FourierTrajectory.at_rest("excite", q0, omega, x[:size].reshape(n, -1),
                                         x[size:].reshape(n, -1))

    def slack(x) -> np.ndarray:
        """≥ 0 when feasible: position, velocity and torque room per joint, normalised."""
        s = trajectory(x).evaluate(t)
        tau = np.array([robot.inverse_dynamics(q, v, a) for q, v, a in zip(s.q, s.qd, s.qdd)])
        return np.concatenate([(hi - s.q.max(0)) / (hi - lo), (s.q.min(0) - lo) / (hi - lo),
                               1 - np.abs(s.qd).max(0) / v_max,
                               1 - np.abs(tau).max(0) / tau_max])

    def objective(x) -> float:
        return float(np.log(regressor_condition(model, trajectory(x), t)))

    from ..blas_threads import one_blas_thread

    # small matrices: threads only contend (measured 30×)
    best = one_blas_thread(_minimise)(objective, slack, size, starts, max_iterations, seed)
    value, x, sol = best
    traj = trajectory(x)
    from ..trajectory import home_trajectory
    home = home_trajectory(robot.home_posture(), lower, upper)
    grid = np.linspace(0, duration, int(points * duration / period), endpoint=False)
    return ExcitationDesign(traj, regressor_condition(model, traj, grid),
                            regressor_condition(model, home, grid), float(np.min(slack(x))),
                            int(sol.nit), str(sol.message))


def _minimise(objective, slack, size: int, starts: int, max_iterations: int, seed: int):
    """(value, x, scipy result) of the best SLSQP run over the random feasible starts."""
    from scipy.optimize import minimize

    rng = np.random.default_rng(seed)
    best = None
    for _ in range(max(1, starts)):
        x0 = _feasible_start(rng.standard_normal(2 * size), slack)
        log.info("excitation start: log cond %.3f at the feasible start", objective(x0))
        sol = minimize(objective, x0, method="SLSQP",
                       constraints=[{"type": "ineq", "fun": slack}],
                       options={"maxiter": max_iterations, "ftol": 1e-6, "eps": 1e-4})
        x = sol.x if np.min(slack(sol.x)) >= 0 else _feasible_start(sol.x, slack)
        value = objective(x)
        log.info("excitation start: log cond %.3f (%s, %d iterations)", value, sol.message,
                 sol.nit)
        if best is None or value < best[0]:
            best = (value, x, sol)
    return best


def _feasible_start(x: np.ndarray, slack, steps: int = 30) -> np.ndarray:
    """x scaled by the largest factor in (0, 1] that keeps `slack` ≥ 0 (bisection; the series
    at scale 0 rests at q0), so the start uses the room the limits leave."""
    if np.min(slack(x)) >= 0:
        return x
    low, high = 0.0, 1.0
    for _ in range(steps):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if np.min(slack(mid * x)) >= 0 else (low, mid)
    if low == 0.0 or np.min(slack(low * x)) < 0:
        raise ConfigError("excitation: no feasible start (is the home posture inside the "
                          "limits and within the torque limits?)")
    return low * x
