"""What is fixed before the loop (`Plan`: grid, reference, sizes) and what the loop fills
(`RawRun`: log rows, statuses, metric accumulators), shared by single and batched runs."""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..controllers.base import Controller, OracleController, ReferenceSample
from ..errors import ConfigError
from ..model.robot import Robot
from ..results.metrics import new_accumulators, window_starts
from .options import SimulationOptions
from .sensor import MeasurementNoise, quantize

log = logging.getLogger(__name__)


@dataclass
class Plan:
    """Everything fixed before the loop: grid, reference, sizes, logged steps (internal)."""

    h: float
    steps: int
    per_sample: int            # m; 0 in continuous time
    delay: int
    grid: np.ndarray           # (2·steps + 1,) steps and half-steps, s
    ref: ReferenceSample       # on `grid`
    limit: np.ndarray          # τ_max, N·m
    n: int
    nz: int
    log_every: int
    error_bound: float
    qstep: float               # encoder resolution, rad (0: exact)
    noise_std: float
    oracle: bool
    hold_reference: bool = True

    @property
    def num_log_rows(self) -> int:
        """Rows of the log: every `log_every`-th step, the last step, one spare for divergence."""
        return self.steps // self.log_every + 2

    @property
    def step_times(self) -> np.ndarray:
        """t_k of the steps k = 0 … steps, s."""
        return self.grid[::2]

    @property
    def final_window_start(self) -> int:
        """First step inside the final-error window (`metrics.window_starts`)."""
        return window_starts(self.step_times)[0]

    @property
    def after5_start(self) -> int:
        """First step with t ≥ `metrics.AFTER_S` (steps + 1 when there is none)."""
        return window_starts(self.step_times)[1]


def check_compatible(robot: Robot, controller: Controller) -> None:
    """Raise ConfigError unless `controller` can drive `robot`."""
    if not isinstance(controller, Controller):
        raise ConfigError(f"controller = {controller!r} is not an oft_control Controller")
    if controller.num_joints != robot.nv:
        raise ConfigError(f"controller is for {controller.num_joints} joints; {robot.name} "
                          f"has {robot.nv}")
    if robot.nq != robot.nv:
        raise ConfigError(f"{robot.name} has nq = {robot.nq} ≠ nv = {robot.nv} (continuous or "
                          f"spherical joints); only revolute/prismatic arms are supported")


def make_plan(robot: Robot, controller: Controller, options: SimulationOptions) -> Plan:
    """Grid, reference signals and sizes of a run (or of a batch sharing them)."""
    h, steps = options.effective_dt, options.num_steps
    rate = options.sensor.sample_rate_hz                    # None: continuous time
    if rate is not None and h != options.dt:
        log.info("dt %.6g s does not divide the sample period %.6g s: using dt = %.6g s",
                 options.dt, 1.0 / rate, h)
    grid = np.linspace(0.0, steps * h, 2 * steps + 1)
    ref = controller.reference(grid)
    return Plan(h=h, steps=steps, per_sample=options.steps_per_sample,
                delay=int(options.sensor.delay_samples), grid=grid, ref=ref,
                limit=robot.effort_limit.copy(), n=robot.nv, nz=controller.state_size,
                log_every=int(options.log_every), error_bound=float(options.error_bound),
                qstep=options.sensor.quantization_step or 0.0,
                noise_std=float(options.sensor.noise_std_rad),
                oracle=isinstance(controller, OracleController),
                hold_reference=bool(options.hold_reference))


def initial_conditions(plan: Plan, controllers, options_list):
    """q(0), v(0) (B, n) and z(0) (B, nz) of each member from its options and controller.

    z(0) comes from the controller's `initial_state` with the first measurement: the exact
    q(0) in continuous time, Q(q(0)) + n_0 in sampled-data mode (computed again, identically,
    inside the loop).
    """
    B, n = len(controllers), plan.n
    q = np.empty((B, n))
    v = np.zeros((B, n))
    z = np.empty((B, plan.nz))
    ref0 = plan.ref.row(0)
    for b, (c, o) in enumerate(zip(controllers, options_list)):
        q[b] = ref0.q + (0.0 if o.q0_offset is None else np.asarray(o.q0_offset, float))
        if o.v0 is not None:
            v[b] = np.asarray(o.v0, float)
        q_meas = q[b]
        if plan.per_sample:
            noise = MeasurementNoise(o.sensor, n, block=1).sample(0)[0]
            q_meas = quantize(q[b], plan.qstep) + noise
        z[b] = np.asarray(c.initial_state(ref0, q_meas), float)
    return q, v, z


@dataclass
class RawRun:
    """What the integration loop produced for B members (internal).

    Arrays: log rows (R, B, ·); `log_step` (R, B) the step index of each row (−1: unused);
    `rows` (B,) rows used; `status` (B,) 0 ok / 1 diverged; `last_step` (B,) last step;
    `stream` (B, 6 + 2n) the metric accumulators (`oft_control.results.metrics`).
    """

    q: np.ndarray
    v: np.ndarray
    z: np.ndarray
    tau_cmd: np.ndarray
    tau_applied: np.ndarray
    q_meas: np.ndarray
    log_step: np.ndarray
    rows: np.ndarray
    status: np.ndarray
    last_step: np.ndarray
    stream: np.ndarray
    wall_time_s: float
    backend: str


def new_raw(plan: Plan, B: int, keep_log: bool = True) -> RawRun:
    """Preallocated, NaN-filled log arrays (a 1-row log when `keep_log` is False)."""
    R, n = (plan.num_log_rows if keep_log else 1), plan.n
    nan = lambda *shape: np.full(shape, np.nan)   # noqa: E731
    stream = new_accumulators(B, n)
    return RawRun(q=nan(R, B, n), v=nan(R, B, n), z=nan(R, B, plan.nz), tau_cmd=nan(R, B, n),
                  tau_applied=nan(R, B, n), q_meas=nan(R, B, n),
                  log_step=np.full((R, B), -1, dtype=np.int64), rows=np.zeros(B, np.int64),
                  status=np.zeros(B, np.int64), last_step=np.full(B, plan.steps, np.int64),
                  stream=stream, wall_time_s=float("nan"), backend="numpy")


# --- the numpy backend ----------------------------------------------------------------------
