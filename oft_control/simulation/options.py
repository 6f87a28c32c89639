"""`SimulationOptions`: duration, step, initial conditions, sensor model, logging, backend."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from ..errors import ConfigError
from .sensor import SensorModel

BACKENDS = ("auto", "numba", "numpy")
"""Valid values of `SimulationOptions.backend`."""
MAX_STEPS = 1e9
"""Largest number of RK4 steps of one run (a guard against typos such as dt = 1e-30)."""
ON_STEP_PERIOD_S = 0.01
"""How often (simulated time, s) a run's ``on_step(t, q)`` observer is called (e.g. a live
view of the arm; the observer throttles itself further)."""
MAX_RUN_BYTES = 4 * 2 ** 30
"""Largest memory a run (or a batch) may ask for up front: log, reference grid, delay line."""


@dataclass(frozen=True)
class SimulationOptions:
    """Settings of one run.

    Attributes:
        duration: simulated time, s (> 0).
        dt: RK4 step, s (> 0, ≤ duration). In sampled-data mode the step actually used is
            T_s/⌈T_s/dt⌉ (see `effective_dt`).
        q0_offset: q(0) − q_d(0), rad (one value per joint, or None for 0).
        v0: q̇(0), rad/s (None for rest).
        error_bound: a tracking error above this (rad) stops the run as diverged.
        sensor: sampling, quantization, noise and delay (default: ideal continuous time).
        log_every: keep every k-th step in the result (the last step is always kept).
        backend: ``"auto"``, ``"numba"`` (compiled OFT kernel) or ``"numpy"`` (any controller).
        hold_reference: sampled-data mode only. True (default): like a digital controller,
            the controller samples its reference (t, q_d, Y_d, Ẏ_d, …) at t_j together with
            the measurement and integrates its state over the period with both held (a
            zero-order-hold discretisation of its ODE). False: only the measurement is held
            and the reference keeps varying within the period.
    """

    duration: float = 20.0
    dt: float = 1e-3
    q0_offset: tuple[float, ...] | None = None
    v0: tuple[float, ...] | None = None
    error_bound: float = np.pi
    sensor: SensorModel = field(default_factory=SensorModel)
    log_every: int = 1
    backend: str = "auto"
    hold_reference: bool = True

    def validated(self, num_joints: int) -> "SimulationOptions":
        """Check ranges and sizes; return self."""
        for name in ("duration", "dt", "error_bound"):
            value = getattr(self, name)
            if not isinstance(value, (int, float, np.floating, np.integer)) \
                    or not np.isfinite(value) or value <= 0:
                raise ConfigError(f"{name} = {value!r} must be a finite number > 0 "
                                  f"({'rad' if name == 'error_bound' else 's'})")
        if self.dt > self.duration:
            raise ConfigError(f"dt = {self.dt} s is longer than duration = {self.duration} s")
        if not isinstance(self.sensor, SensorModel):
            raise ConfigError(f"sensor = {self.sensor!r} must be a SensorModel")
        if self.sensor.sample_rate_hz is not None:          # not is_continuous
            period = 1.0 / self.sensor.sample_rate_hz
            if not period <= self.duration:
                raise ConfigError(
                    f"sample_rate_hz = {self.sensor.sample_rate_hz:g} Hz is a sample period of "
                    f"{period:.3g} s, longer than the run ({self.duration:g} s): the controller "
                    f"would never sample again; give at least {1 / self.duration:.3g} Hz",
                    value=self.sensor.sample_rate_hz,
                    valid=f">= {1 / self.duration:.3g}")
        h = self.effective_dt
        steps = self.duration / h
        if not steps <= MAX_STEPS:
            raise ConfigError(f"duration {self.duration} s at a step of {h:.3g} s is "
                              f"{steps:.3g} steps; at most {MAX_STEPS:.0e} are allowed")
        if abs(steps - round(steps)) > 1e-6 * steps:
            what = (f"dt = {h} s" if self.sensor.is_continuous else
                    f"dt = {h} s (= T_s/{self.steps_per_sample} for "
                    f"{self.sensor.sample_rate_hz} Hz)")
            raise ConfigError(f"duration {self.duration} s is not a whole number of steps {what}")
        for name in ("q0_offset", "v0"):
            value = getattr(self, name)
            if value is not None and np.asarray(value).shape != (num_joints,):
                raise ConfigError(f"{name} = {np.atleast_1d(value).tolist()} needs {num_joints} "
                                  f"values (one per joint)")
        if isinstance(self.log_every, bool) or int(self.log_every) != self.log_every \
                or self.log_every < 1:
            raise ConfigError(f"log_every = {self.log_every!r} must be a whole number ≥ 1")
        if not isinstance(self.hold_reference, (bool, np.bool_)):
            raise ConfigError(f"hold_reference = {self.hold_reference!r} must be True or False")
        if self.backend not in BACKENDS:
            raise ConfigError(f"backend = {self.backend!r}; valid: {list(BACKENDS)}")
        if self.sensor.sample_rate_hz is not None:          # not is_continuous
            samples = self.num_steps // self.steps_per_sample + 1
            if self.sensor.delay_samples >= samples:
                raise ConfigError(f"delay_samples = {self.sensor.delay_samples} is not shorter "
                                  f"than the run ({samples} samples of "
                                  f"{1 / self.sensor.sample_rate_hz:g} s)")
        return self

    def memory_bytes(self, num_joints: int, state_size: int, num_parameters: int,
                     members: int = 1, keep_log: bool = True) -> int:
        """What a run of these options allocates up front, bytes (an estimate within ≈10 %):
        the log (rows × members × (5n + nz)), the reference on the grid of steps and
        half-steps (q_d … q⃛_d, Y_d, Ẏ_d) and the delay line."""
        n, rows = num_joints, (self.num_steps // self.log_every + 2 if keep_log else 1)
        grid = 2 * self.num_steps + 1
        log = rows * members * (5 * n + state_size) * 8
        ref = grid * (5 * n + 2 * n * max(num_parameters, 0)) * 8
        delay = (self.sensor.delay_samples + 1) * members * n * 16
        return int(log + ref + delay)

    def check_memory(self, num_joints: int, state_size: int, num_parameters: int,
                     members: int = 1, keep_log: bool = True) -> None:
        """Raise `ConfigError` when `memory_bytes` exceeds `MAX_RUN_BYTES`, with the figures."""
        need = self.memory_bytes(num_joints, state_size, num_parameters, members, keep_log)
        if need > MAX_RUN_BYTES:
            raise ConfigError(
                f"this run would allocate ≈ {need / 2 ** 30:.3g} GiB (duration {self.duration:g} s "
                f"at a step of {self.effective_dt:.3g} s = {self.num_steps} steps, log_every "
                f"{self.log_every}, {members} member(s)); the limit is "
                f"{MAX_RUN_BYTES / 2 ** 30:g} GiB: shorten the run, raise log_every or use a "
                f"batch without logs")

    @property
    def steps_per_sample(self) -> int:
        """RK4 steps per sample period m (0 in continuous time)."""
        return 0 if self.sensor.is_continuous else self.sensor.steps_per_sample(self.dt)[0]

    @property
    def effective_dt(self) -> float:
        """The RK4 step used, s: `dt`, or T_s/m in sampled-data mode."""
        return self.dt if self.sensor.is_continuous else self.sensor.steps_per_sample(self.dt)[1]

    @property
    def num_steps(self) -> int:
        """Number of RK4 steps."""
        return int(round(self.duration / self.effective_dt))

    def to_dict(self) -> dict:
        """JSON-ready copy (vectors as lists of floats, the sensor as a dict)."""
        out = asdict(self)
        for name in ("q0_offset", "v0"):
            if out[name] is not None:
                out[name] = [float(x) for x in np.asarray(out[name], float)]
        return out


def on_step_every(h: float) -> int:
    """Steps between two calls of an ``on_step`` observer for a step `h` (s)."""
    return max(1, int(round(ON_STEP_PERIOD_S / h)))
