"""Closed-loop simulation: Pinocchio plant (ABA), actuator saturation, fixed-step RK4.

The controller sees only t and the measured q. Its state z is integrated together with the
plant state (q, v) by classical RK4 with step `dt`; the reference signals (q_d, Y_d, Ẏ_d, τ_d)
are computed once on the grid of steps and half-steps before the loop.
"""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass

import numpy as np
import pinocchio as pin

from .controllers.base import Controller, OracleController
from .errors import ConfigError, format_vector
from .regressor import Regressor
from .results import SimResult
from .robot import Robot

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SimulationOptions:
    """Settings of one run.

    Attributes:
        duration: simulated time, s (> 0).
        dt: RK4 step, s (> 0, ≤ duration).
        q0_offset: q(0) − q_d(0), rad (one value per joint, or None for 0).
        v0: q̇(0), rad/s (None for rest).
        error_bound: a tracking error above this (rad) stops the run as diverged.
    """

    duration: float = 20.0
    dt: float = 1e-3
    q0_offset: tuple[float, ...] | None = None
    v0: tuple[float, ...] | None = None
    error_bound: float = np.pi

    def validated(self, num_joints: int) -> "SimulationOptions":
        """Check ranges and sizes; return self."""
        for name in ("duration", "dt", "error_bound"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ConfigError(f"{name} = {value!r} must be a finite number > 0 (seconds"
                                  f"{'' if name != 'error_bound' else ' → rad'})")
        if self.dt > self.duration:
            raise ConfigError(f"dt = {self.dt} s is longer than duration = {self.duration} s")
        steps = self.duration / self.dt
        if abs(steps - round(steps)) > 1e-6 * steps:
            raise ConfigError(f"duration {self.duration} s is not a whole number of steps "
                              f"dt = {self.dt} s")
        for name in ("q0_offset", "v0"):
            value = getattr(self, name)
            if value is not None and np.asarray(value).shape != (num_joints,):
                raise ConfigError(f"{name} = {np.atleast_1d(value).tolist()} needs {num_joints} "
                                  f"values (one per joint)")
        return self

    @property
    def num_steps(self) -> int:
        """Number of RK4 steps."""
        return int(round(self.duration / self.dt))


def simulate(robot: Robot, controller: Controller, options: SimulationOptions | None = None,
             regressor: Regressor | None = None, config: dict | None = None) -> SimResult:
    """Run the closed loop and return the logged `SimResult`.

    Args:
        robot: the plant (its true inertias and effort limits τ_max, N·m).
        controller: an output-feedback controller (sees t and measured q only).
        options: duration, step, initial conditions.
        regressor: used to express the plant's true parameters θ (for evaluation only);
            defaults to the controller's own regressor, if it has one.
        config: extra entries stored in the result's configuration.
    """
    options = (options or SimulationOptions()).validated(robot.nv)
    # Oracle controllers (typed as such) are the only ones handed the true velocity.
    oracle = isinstance(controller, OracleController)
    if controller.num_joints != robot.nv:
        raise ConfigError(f"controller is for {controller.num_joints} joints; {robot.name} "
                          f"has {robot.nv}")
    if robot.nq != robot.nv:
        raise ConfigError(f"{robot.name} has nq = {robot.nq} ≠ nv = {robot.nv} (continuous or "
                          f"spherical joints); only revolute/prismatic arms are supported")
    n, h, steps = robot.nv, options.dt, options.num_steps
    grid = np.linspace(0.0, steps * h, 2 * steps + 1)            # steps and half-steps
    ref = controller.reference(grid)
    rows = ref.rows()
    limit = robot.effort_limit
    model, data = robot.model, robot.data
    aba = pin.aba

    q = ref.q[0] + (np.zeros(n) if options.q0_offset is None else np.asarray(options.q0_offset, float))
    v = np.zeros(n) if options.v0 is None else np.asarray(options.v0, float).copy()
    z = controller.initial_state(rows[0], q)
    nz = z.shape[0]

    log_q = np.empty((steps + 1, n))
    log_v = np.empty((steps + 1, n))
    log_z = np.empty((steps + 1, nz))
    log_tau = np.empty((steps + 1, n))
    log_tau_a = np.empty((steps + 1, n))

    def field(i, q, v, z):
        tau, z_dot = (controller.evaluate_with_velocity(rows[i], q, v, z) if oracle
                      else controller.evaluate(rows[i], q, z))
        tau_a = np.clip(tau, -limit, limit)
        return aba(model, data, q, v, tau_a), z_dot, tau, tau_a

    status, message, last = "ok", "", steps
    start = time.perf_counter()
    with np.errstate(all="ignore"):
        for k in range(steps):
            a1, zd1, tau, tau_a = field(2 * k, q, v, z)
            log_q[k], log_v[k], log_z[k], log_tau[k], log_tau_a[k] = q, v, z, tau, tau_a
            v1 = v
            q2, v2, z2 = q + 0.5 * h * v1, v + 0.5 * h * a1, z + 0.5 * h * zd1
            a2, zd2, _, _ = field(2 * k + 1, q2, v2, z2)
            q3, v3, z3 = q + 0.5 * h * v2, v + 0.5 * h * a2, z + 0.5 * h * zd2
            a3, zd3, _, _ = field(2 * k + 1, q3, v3, z3)
            q4, v4, z4 = q + h * v3, v + h * a3, z + h * zd3
            a4, zd4, _, _ = field(2 * k + 2, q4, v4, z4)
            q = q + (h / 6) * (v1 + 2 * v2 + 2 * v3 + v4)
            v = v + (h / 6) * (a1 + 2 * a2 + 2 * a3 + a4)
            z = z + (h / 6) * (zd1 + 2 * zd2 + 2 * zd3 + zd4)
            err = np.max(np.abs(ref.q[2 * k + 2] - q))
            if not (err <= options.error_bound and np.isfinite(v).all() and np.isfinite(z).all()):
                status, last = "diverged", k + 1
                message = (f"stopped at t = {(k + 1) * h:.3f} s: tracking error "
                           f"{format_vector(ref.q[2 * k + 2] - q, 'rad')} exceeds the bound "
                           f"{options.error_bound:.3g} rad or the state is not finite")
                log.warning("%s", message)
                break
        if status == "ok":
            _, _, tau, tau_a = field(2 * steps, q, v, z)
        else:
            tau = tau_a = np.full(n, np.nan)
        log_q[last], log_v[last], log_z[last], log_tau[last], log_tau_a[last] = q, v, z, tau, tau_a
    wall = time.perf_counter() - start

    keep = slice(0, last + 1)
    ref_log = ref.row(slice(0, 2 * last + 1, 2))
    theta_hat = controller.parameter_estimate(ref_log, log_q[keep], log_z[keep])
    filt = controller.filter_output(ref_log, log_q[keep], log_z[keep])
    own_regressor = regressor or getattr(controller, "regressor", None)
    theta_true = (own_regressor.true_parameters(robot) if own_regressor is not None
                  else np.zeros(0))
    full_config = {
        "robot": {"name": robot.name, "urdf": str(robot.urdf_path) if robot.urdf_path else None,
                  "torque_limit_Nm": limit.tolist(), "joint_names": robot.joint_names},
        "trajectory": controller.trajectory.to_dict(),
        "controller": controller.config(),
        "simulation": {k: (list(v) if isinstance(v, tuple) else v)
                       for k, v in asdict(options).items()},
        **(config or {}),
    }
    return SimResult(
        t=grid[0:2 * last + 1:2], q=log_q[keep], v=log_v[keep], q_desired=ref_log.q,
        qd_desired=ref_log.qd, tau_cmd=log_tau[keep], tau_applied=log_tau_a[keep],
        theta_hat=theta_hat if theta_hat is not None else np.zeros((last + 1, 0)),
        filter_output=filt if filt is not None else np.zeros((last + 1, n)),
        controller_state=log_z[keep], theta_true=theta_true, torque_limit=limit.copy(),
        joint_names=robot.joint_names, status=status, message=message, config=full_config,
        wall_time_s=wall)
