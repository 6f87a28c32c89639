"""One closed-loop run (`simulate`) and its result (`build_result`): backend choice, step check,
the numpy loop's plumbing, the run's status and configuration.

The controller sees only t and the measured q (an `OracleController` also gets the true v, and
says so in its type). Its state z is integrated together with the plant state (q, v) by
classical RK4 with step `dt`; the reference signals (q_d, Y_d, Ẏ_d, τ_d) are computed once on
the grid of steps and half-steps before the loop.

Two modes (see `oft_control.simulation.sensor`):

* continuous time (the default `SensorModel()`): the controller is evaluated at every RK4
  stage on the exact stage state;
* sampled data (``SensorModel(sample_rate_hz=...)``): at each sample instant the sensor is read
  (quantization, noise, delay) and τ is computed and held; the step is T_s/m so the
  integration restarts at every sample instant; z is integrated over the period with the
  measurement held.

Two backends compute the same thing: ``"numba"`` (the compiled loop, `simulation.kernels`, for
controllers that opt in through `Controller.kernel_parameters`) and ``"numpy"`` (any controller,
through its ``evaluate``; `simulation.loop_numpy`). ``"auto"`` takes the kernel when it can. The
plant is ``pin.aba`` in the WORLD convention, the same arithmetic as ``pin.abaInParallel``, so a
member of a batch (`simulation.batch`) reproduces its single run bit for bit on the numba
backend.
"""

from __future__ import annotations

import logging

import numpy as np

from ..controllers.base import Controller, OracleController, ReferenceSample
from ..errors import ConfigError, format_vector
from ..model.robot import Robot
from ..regressor.base import Regressor
from ..results.provenance import package_version, robot_files_digest
from ..results.sim_result import SimResult
from .loop_numpy import NumpyLoop, State
from .options import SimulationOptions
from .plan import Plan, RawRun, check_compatible, initial_conditions, make_plan, new_raw
from .plant import PinocchioPlant, as_plant
from .sensor import MeasurementNoise

log = logging.getLogger(__name__)


def controller_function(controller: Controller, rows: list[ReferenceSample]):
    """``ctrl(i, q_meas, v_meas, z)`` for the numpy backend.

    An `OracleController` gets the true (held) velocity through `evaluate_with_velocity`;
    every other controller only `evaluate(ref, q_meas, z)`.
    """
    if isinstance(controller, OracleController):
        return lambda i, q, v, z: controller.evaluate_with_velocity(rows[i], q, v, z)
    evaluate = controller.evaluate
    return lambda i, q, v, z: evaluate(rows[i], q, z)


def post_sample_function(controller: Controller, rows: list[ReferenceSample]):
    """``post(i, q_meas, z) -> z`` when the controller overrides `post_sample`, else None."""
    if type(controller).post_sample is Controller.post_sample:
        return None
    return lambda i, q, z: controller.post_sample(rows[i], q, z)


def reference_rows(ref: ReferenceSample) -> list[ReferenceSample]:
    """All samples of a grid as `ReferenceSample` views (built without `dataclasses.fields`)."""
    optional = [ref.regressor, ref.regressor_rate, ref.torque]
    return [ReferenceSample(ref.t[i], ref.q[i], ref.qd[i], ref.qdd[i], ref.qddd[i],
                            *(None if a is None else a[i] for a in optional))
            for i in range(len(ref.t))]


# --- backend choice ---------------------------------------------------------------------------

def choose_backend(requested: str, controllers, plant: PinocchioPlant | None = None) -> str:
    """The backend a run uses for `requested` (``auto``/``numba``/``numpy``): the compiled
    kernel when it implements the controllers (`Controller.kernel_parameters`) and the plant."""
    if requested == "numpy":
        return "numpy"
    from . import kernels
    why = kernels.unsupported(controllers, plant)
    if requested == "numba" and why:
        raise ConfigError(f"backend 'numba' is not available: {why}; use backend='numpy' "
                          f"or 'auto'")
    return "numpy" if why else "numba"


def run_status(plan: Plan, raw: RawRun, b: int, peak_cmd: np.ndarray) -> tuple[str, str]:
    """("ok" | "diverged", message) of member b: stopped early, or a blown-up command."""
    if raw.status[b] != 0:
        k = int(raw.last_step[b])
        return "diverged", (f"stopped at t = {k * plan.h:.3f} s: the tracking error exceeds "
                            f"the bound {plan.error_bound:.3g} rad or the state is not finite")
    worst = np.max(np.asarray(peak_cmd, float) / plan.limit) if len(peak_cmd) else 0.0
    if not worst <= ABSURD_TORQUE_FACTOR:
        return "diverged", (f"the commanded torque reached {format_vector(peak_cmd, 'N·m', 3)}, "
                            f"{worst:.3g} × the limit (> {ABSURD_TORQUE_FACTOR:g} ×): the "
                            f"controller state blew up (check the gains, e.g. adaptation_gain)")
    return "ok", ""


# --- single run -----------------------------------------------------------------------------

ABSURD_TORQUE_FACTOR = 1e3
"""A commanded torque above this many times τ_max marks the run as diverged (the controller
state blew up: e.g. an adaptation gain of 1e300)."""
RK4_STABILITY = 2.5
"""Largest rate × step kept for the controller's fastest mode (RK4 is stable to ≈ 2.78)."""


def check_step(controller: Controller, options: SimulationOptions) -> None:
    """Refuse a step too coarse for the controller's fastest mode (`Controller.fastest_rate`)."""
    rate = controller.fastest_rate()
    h = options.effective_dt
    if rate is not None and rate * h > RK4_STABILITY:
        raise ConfigError(f"dt = {h:g} s is too coarse for {controller.name}: its fastest mode "
                          f"has a rate of {rate:.4g} 1/s, and RK4 needs rate × dt ≤ "
                          f"{RK4_STABILITY:g}, i.e. dt ≤ {RK4_STABILITY / rate:.3g} s")


def integrate_numpy(plan: Plan, ctrl, accel, q, v, z, noise: MeasurementNoise | None,
                    raw: RawRun, keep_log: bool = True, streaming: bool = False,
                    post_sample=None, lag=None, w=None, on_step=None) -> RawRun:
    """The numpy loop (`loop_numpy.NumpyLoop`) from (q, v, z[, w]) for one member or a batch."""
    loop = NumpyLoop(plan, ctrl, accel, raw, lag=lag, noise=noise, post_sample=post_sample,
                     keep_log=keep_log, streaming=streaming, on_step=on_step)
    return loop.run(State(q, v, z, w))


def lag_function(plant: PinocchioPlant):
    """``lag(sat(τ), τ_a) -> τ̇_a`` of the plant's actuators, or None without lag."""
    return plant.lag_rate if plant.has_lag else None


def simulate(robot: Robot | PinocchioPlant, controller: Controller,
             options: SimulationOptions | None = None, regressor: Regressor | None = None,
             config: dict | None = None, on_step=None) -> SimResult:
    """Run the closed loop and return the logged `SimResult`.

    Args:
        robot: the plant: a `Robot` (its true inertias and effort limits τ_max, N·m) or a
            `PinocchioPlant` (a robot plus friction and actuator lag).
        controller: an output-feedback controller (sees t and measured q only), or an
            `OracleController`, which also gets the true velocity (held in sampled mode).
        options: duration, step, initial conditions, sensor model, logging, backend.
        regressor: used to express the plant's true parameters θ (for evaluation only);
            defaults to the controller's own regressor, if it has one.
        config: extra entries stored in the result's configuration.
        on_step (Callable | None): ``on_step(t, q)`` called as the run advances, every
            `options.ON_STEP_PERIOD_S` of simulated time (t in s, q the plant's joint
            positions in rad, a view valid during the call only), e.g. to draw the arm live.
            The loop does nothing else for it: its cost is the observer's own.
    """
    plant = as_plant(robot)
    robot = plant.robot
    options = (options or SimulationOptions()).validated(robot.nv)
    check_compatible(robot, controller)
    check_step(controller, options)
    plant.check_lag_step(options.effective_dt)
    options.check_memory(robot.nv, controller.state_size, _num_parameters(controller))
    plan = make_plan(robot, controller, options)
    q, v, z = initial_conditions(plan, [controller], [options])
    backend = choose_backend(options.backend, [controller], plant)
    raw = new_raw(plan, 1)
    if backend == "numba":
        from . import kernels
        raw = kernels.integrate(plan, [controller], plant, q, v, z, [options.sensor.seed], raw,
                                on_step=on_step)
    else:
        noise = MeasurementNoise(options.sensor, plan.n) if plan.per_sample else None
        rows = reference_rows(plan.ref)
        w = initial_torque(plant, plan, controller, q, z)
        raw = integrate_numpy(plan, controller_function(controller, rows),
                              plant.accelerations(), q[0], v[0], z[0], noise, raw,
                              post_sample=post_sample_function(controller, rows),
                              lag=lag_function(plant), w=None if w is None else w[0],
                              on_step=on_step)
    return build_result(plan, raw, 0, plant, controller, options, regressor, config)


def initial_torque(plant: PinocchioPlant, plan: Plan, controller: Controller, q, z):
    """τ_a(0) of a lagging actuator: sat(τ_cmd(0)) (the actuator starts at its command)."""
    if not plant.has_lag:
        return None
    ref0 = plan.ref.row(0)
    if isinstance(controller, OracleController):
        tau = controller.evaluate_with_velocity(ref0, q, np.zeros_like(q), z)[0]
    else:
        tau = controller.evaluate(ref0, q, z)[0]
    return np.clip(np.asarray(tau, float), -plan.limit, plan.limit)


def _num_parameters(controller: Controller) -> int:
    regressor = getattr(controller, "regressor", None)
    return 0 if regressor is None else regressor.num_parameters


def build_result(plan: Plan, raw: RawRun, b: int, plant: Robot | PinocchioPlant,
                 controller: Controller, options: SimulationOptions,
                 regressor: Regressor | None = None, config: dict | None = None) -> SimResult:
    """The `SimResult` of member b of a raw run."""
    plant = as_plant(plant)
    robot = plant.robot
    rows = int(raw.rows[b])
    steps_logged = raw.log_step[:rows, b]
    q, v, z = raw.q[:rows, b], raw.v[:rows, b], raw.z[:rows, b]
    q_meas = raw.q_meas[:rows, b]
    tau_cmd = raw.tau_cmd[:rows, b]
    finite = np.where(np.isfinite(tau_cmd), np.abs(tau_cmd), 0.0)
    status, message = run_status(plan, raw, b, finite.max(axis=0, initial=0.0))
    if message:
        log.warning("%s", message)
    ref_log = plan.ref.row(2 * steps_logged)
    theta_hat = controller.parameter_estimate(ref_log, q_meas, z)
    filt = controller.filter_output(ref_log, q_meas, z)
    own_regressor = regressor or getattr(controller, "regressor", None)
    theta_true = (own_regressor.plant_parameters(robot, plant.friction)
                  if own_regressor is not None else np.zeros(0))
    return SimResult(
        t=plan.grid[2 * steps_logged], q=q.copy(), v=v.copy(), q_desired=ref_log.q,
        qd_desired=ref_log.qd, tau_cmd=tau_cmd.copy(),
        tau_applied=raw.tau_applied[:rows, b].copy(),
        theta_hat=theta_hat if theta_hat is not None else np.zeros((rows, 0)),
        filter_output=filt if filt is not None else np.zeros((rows, plan.n)),
        controller_state=z.copy(), theta_true=theta_true, torque_limit=plan.limit.copy(),
        joint_names=robot.joint_names, status=status, message=message,
        config=result_config(plan, raw, plant, controller, options, config),
        wall_time_s=raw.wall_time_s)


def result_config(plan: Plan, raw: RawRun, plant: PinocchioPlant, controller: Controller,
                  options: SimulationOptions, extra: dict | None = None) -> dict:
    """Everything that produced a run (so that a result describes itself)."""
    robot = plant.robot
    sim = options.to_dict()
    sim.update(dt_effective=plan.h, steps_per_sample=plan.per_sample, backend=raw.backend)
    return {
        "robot": {"name": robot.name, "urdf": str(robot.urdf_path) if robot.urdf_path else None,
                  "files_digest": robot_files_digest(robot.urdf_path, robot.package_dirs),
                  "torque_limit_Nm": plan.limit.tolist(), "joint_names": robot.joint_names,
                  "package_dirs": [str(d) for d in robot.package_dirs],
                  "locked_joints": dict(robot.locked_joints)},
        "plant": plant.describe(),
        "oft_control_version": package_version(),
        "trajectory": controller.trajectory.to_dict(),
        "controller": controller.config(),
        "simulation": sim,
        **(extra or {}),
    }
