"""The controller in your own loop: `OnlineController`, the sampled-data OFT law one tick at a time.

A user's loop (a MuJoCo script, a hardware driver's 1 kHz callback, a ROS 2 node) reads the
joint positions at t_j = j·T_s and calls ``tau = controller.step(t_j, q_j)``. Each call runs,
through the compiled kernel's own functions (`simulation.kernels.sample._sample_step`), what the
sampled-data simulator does at a sample instant:

* the held reading y_j (as given, or — with ``emulate_sensor`` — Q(q_j) + n_j through the
  delay line of the run's `SensorModel`, exactly as the simulator reads its plant);
* τ_j = Y_d θ̂ + K_ϑ tanh ϑ + K_σ tanh σq̃ with the reference q_d, Y_d, Ẏ_d of t_j, returned
  saturated, sat(τ_j) = clip(τ_j, −τ_max, τ_max), N·m, to be held (ZOH) until t_{j+1};
* (x_c, z) carried over [t_j, t_j + T_s) by the simulator's m RK4 substeps with the reading
  and the reference held (a ZOH discretisation of the controller ODE, docs/theory.md).

The reference of t_j is evaluated when the tick needs it (``reference="online"``: the
trajectory, Y_d and Ẏ_d at that one time, as the simulator computes them on its grid) or read
from a table computed at construction (``reference="precomputed"``, up to `horizon` s; later
samples are evaluated online); `prepare()` after sending τ evaluates the next tick's online
reference off the critical path. All give the same numbers.

Ticks: after ``reset(t0, q0)`` (t0 a whole number of samples; q0 is the sample-0 reading that
initialises z) the ticks are t0, t0 + T_s, …; `step` refuses a t more than `clock_tolerance`
from the next instant. A tick at t_next + k·T_s (k ≥ 1 samples skipped) is refused too, unless
``missed="hold"``: the k skipped samples then run with the previous reading held (z flows on,
the reference advances, their τ is not sent — the actuator held the last one) and
`TickStatus.missed` = k. A reading that is not finite or lies outside the joint limits
by more than `reading_margin` is not used: the previous reading is held for that tick, the
returned τ is the law's saturated τ on it, and `TickStatus.reading_ok` is False. τ is never NaN:
if the state stops being finite the controller returns zeros, sets `TickStatus.diverged` and
refuses further ticks until `reset`.
"""

from __future__ import annotations

import copy
import logging
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ConfigError, OftError, UsageError, format_vector

if TYPE_CHECKING:
    from ..simulation.sensor import MeasurementNoise
    from .run_spec import BuiltRun

log = logging.getLogger(__name__)

REFERENCE_MODES = ("online", "precomputed")
MISSED_POLICIES = ("refuse", "hold")
REFUSED, SATURATED, DIVERGED = 1, 2, 4
"""Flags of `kernels.sample._sample_step`: reading refused, τ saturated, state not finite."""


class TickError(OftError):
    """A tick at a time that is not the controller's next sample instant."""


@dataclass(frozen=True)
class TickStatus:
    """What the last tick did.

    Attributes:
        sample: sample index j (t_j = j·T_s).
        reading_ok: False when the reading was refused (not finite, or out of range) and the
            previous reading was held instead.
        saturated: True when some |τ_cmd,i| exceeded τ_max,i.
        missed: samples skipped before this tick (``missed="hold"`` only).
        diverged: True when the controller state stopped being finite (τ = 0 returned).
    """

    sample: int
    reading_ok: bool = True
    saturated: bool = False
    missed: int = 0
    diverged: bool = False


@dataclass(frozen=True)
class OnlineSnapshot:
    """Everything `OnlineController.restore` needs to continue bit for bit (copies)."""

    work: np.ndarray
    next_sample: int | None
    start: int
    out: np.ndarray
    flags: tuple[int, int]
    noise: MeasurementNoise | None


class OnlineController:
    """The sampled-data adaptive (or fixed-model) OFT law of a run, stepped by the user's loop.

    Args:
        controller: an OFT controller that opts into the compiled loop
            (`Controller.kernel_parameters`: ``adaptive_oft``, ``oft_fixed_model``).
        options: the run's `SimulationOptions` (its sensor needs a sample rate; RK4 substeps
            m = ⌈T_s/dt⌉ and the simulator's grid spacing come from it).
        torque_limit: τ_max per joint, N·m.
        position_limits: (lower, upper) joint limits, rad, for the reading check (None: none).
        reference: ``"online"`` or ``"precomputed"`` (see the module docstring).
        horizon: seconds covered by the precomputed table (default: the options' duration).
        emulate_sensor: True: `step` gets the plant's true q and applies the sensor model
            (quantisation, seeded noise, delay) as the simulator does; False (default): the
            reading is the real sensor's and is used as given.
        clock_tolerance: accepted |t − t_next|, s (default T_s/4).
        missed: ``"refuse"`` (default) or ``"hold"`` for ticks that come whole periods late.
        reading_margin: how far outside the joint limits a reading may lie, rad.
    """

    def __init__(self, controller, options, torque_limit, position_limits=None, *,
                 reference: str = "online", horizon: float | None = None,
                 emulate_sensor: bool = False, clock_tolerance: float | None = None,
                 missed: str = "refuse", reading_margin: float = 0.1) -> None:
        from ..simulation import kernels
        from ..simulation.options import MAX_RUN_BYTES
        if controller.kernel_parameters() is None:
            raise ConfigError(f"controller {controller.name!r} has no compiled law; the online "
                              f"controller runs adaptive_oft or oft_fixed_model",
                              value=controller.name, valid=["adaptive_oft", "oft_fixed_model"])
        sensor = options.sensor
        if sensor.is_continuous:
            raise ConfigError("the online controller is a sampled-data law: give the sensor a "
                              "sample rate (SensorModel(sample_rate_hz=…), --sample-rate HZ)")
        if not options.hold_reference:
            raise ConfigError("hold_reference = False: the online controller samples its "
                              "reference with the reading (hold_reference = True)")
        _choice("reference", reference, REFERENCE_MODES)
        _choice("missed", missed, MISSED_POLICIES)
        self.controller, self.options, self.sensor = controller, options, sensor
        self.trajectory, self.regressor = controller.trajectory, controller.regressor
        self.n, self.nz, self.p = controller.num_joints, controller.state_size, \
            self.regressor.num_parameters
        self.sample_period = 1.0 / float(sensor.sample_rate_hz)
        self.per_sample = options.steps_per_sample
        h, steps = options.effective_dt, options.num_steps
        self.spacing = (steps * h) / (2 * steps)     # the simulator's grid step, s
        self.limit = np.asarray(torque_limit, float).copy()
        self.emulate_sensor = bool(emulate_sensor)
        self.delay = int(sensor.delay_samples) if self.emulate_sensor else 0
        self.clock_tolerance = (self.sample_period / 4 if clock_tolerance is None
                                else float(clock_tolerance))
        if not 0 < self.clock_tolerance < self.sample_period / 2:
            raise ConfigError(f"clock_tolerance = {clock_tolerance!r} s must lie in (0, T_s/2) "
                              f"= (0, {self.sample_period / 2:g}) s", value=clock_tolerance)
        self.missed_policy, self.reference_mode = missed, reference
        if not (np.isfinite(reading_margin) and reading_margin >= 0):
            raise ConfigError(f"reading_margin = {reading_margin!r} rad must be a finite "
                              f"number ≥ 0", value=reading_margin)
        lo, hi = (np.full(self.n, -np.inf), np.full(self.n, np.inf)) if position_limits is None \
            else (np.asarray(position_limits[0], float), np.asarray(position_limits[1], float))
        noisy = self.emulate_sensor and sensor.noise_std_rad > 0
        self._chunk = 1024 if noisy else 1
        self._noise: MeasurementNoise | None = None
        rows = 1
        if reference == "precomputed":
            horizon = options.duration if horizon is None else float(horizon)
            if not (np.isfinite(horizon) and horizon > 0):
                raise ConfigError(f"horizon = {horizon!r} s must be a finite number > 0")
            rows = int(np.floor(horizon / self.sample_period + 1e-9)) + 1
            need = rows * (self.n + 2 * self.n * self.p) * 8
            if need > MAX_RUN_BYTES:
                raise ConfigError(f"horizon = {horizon:g} s needs a reference table of "
                                  f"≈ {need / 2 ** 30:.3g} GiB (limit {MAX_RUN_BYTES / 2 ** 30:g} "
                                  f"GiB): shorten it or use reference='online'", value=horizon)
        qstep = (sensor.quantization_step or 0.0) if self.emulate_sensor else 0.0
        self._ci, self._f, view = kernels.sample_buffer(
            controller, self.limit, self.per_sample, h, qstep, self.delay, rows + 1, self._chunk)
        self._step = kernels.sample_step()
        self._ref, self._work, self._noise_view = view["ref"], view["work"], view["noise"]
        wofs = view["work_offsets"]
        self._z = self._work[wofs[kernels.W_Z]:wofs[kernels.W_Z] + self.nz]
        self._qm = self._work[wofs[kernels.W_QM]:wofs[kernels.W_QM] + self.n]
        self._table_rows = rows if reference == "precomputed" else 0
        self._scratch = rows                         # the row an online tick writes
        self._prepared: int | None = None            # the sample whose row is in it
        for j in range(self._table_rows):
            self._write_reference(j, j)
        self._out = view["out"]                      # τ_cmd, θ̂, sat(τ_cmd), z_j
        self._tau = self._out[self.n + self.p:2 * self.n + self.p]
        self._bounds = view["bounds"]
        self._bounds[:] = np.concatenate([lo - reading_margin, hi + reading_margin])
        self._ob, self._oo = view["o_bounds"], view["o_out"]
        self._flags = self._missed = 0
        self._next: int | None = None                # None until `reset`
        self._start = 0                              # the sample of the last `reset`
        self._dummy = np.zeros(self.n)
        self.built: BuiltRun | None = None
        """The `BuiltRun` of `from_spec` (robot, spec: what a recorder writes), else None."""

    @classmethod
    def from_spec(cls, spec, **kwargs) -> "OnlineController":
        """The controller of a `RunSpec`, built as ``oft run`` builds it (robot, trajectory,
        gains or preset file, θ̂(0), sensor with its sample rate, torque limits); keyword
        arguments go to the constructor."""
        from .run_spec import build_run
        built = build_run(spec)
        online = cls(built.controller, built.options, built.robot.effort_limit,
                     built.robot.position_limits, **kwargs)
        online.built = built
        return online

    # --- the reference -------------------------------------------------------------------
    def _write_reference(self, j: int, row: int) -> None:
        """q_d, Y_d (and Ẏ_d) of sample j into reference row `row` (the kernel's layout)."""
        index = 2 * self.per_sample * j
        s, y, y_dot = self.regressor.along_trajectory_at(self.trajectory, index, self.spacing)
        n, np_ = self.n, self.n * self.p
        r = self._ref[row]
        r[:n] = s.q
        r[n:n + np_] = y.ravel()
        if r.size > n + np_:
            r[n + np_:] = y_dot.ravel()

    def _row(self, j: int) -> int:
        if j < self._table_rows:
            return j
        if self._prepared != j:
            if self._table_rows and j == self._table_rows:
                log.info("sample %d is past the precomputed reference (%d samples): "
                         "evaluating online from here", j, self._table_rows)
            self._write_reference(j, self._scratch)
        self._prepared = None
        return self._scratch

    def prepare(self) -> None:
        """Evaluate the reference of the next tick now (``reference="online"``): call it after
        sending τ, and the next `step` only runs the law (its latency from reading to τ
        drops to that of a precomputed reference). Optional; the same numbers either way."""
        if self._next is not None and self._next >= self._table_rows \
                and self._prepared != self._next:
            self._write_reference(self._next, self._scratch)
            self._prepared = self._next

    # --- ticks ---------------------------------------------------------------------------
    def reset(self, t0: float, q0) -> None:
        """Start at t0 (s, a whole number of samples T_s) from the reading q0 (rad; with
        ``emulate_sensor`` the true q0): z(t0) from the law's `initial_state`. The first
        `step` is at t0 itself (q0 is sample 0)."""
        j0 = self._sample_index(t0, "t0")
        q0 = self._vector(q0, "q0")
        if not self._reading_ok(q0):
            raise ConfigError(f"q0 = {format_vector(q0, 'rad')} is not a usable reading (not "
                              f"finite or outside the joint limits)", value=q0.tolist())
        self._work[:] = 0.0
        self._prepared = None
        if self.emulate_sensor and self.sensor.noise_std_rad > 0:
            from ..simulation.sensor import MeasurementNoise
            self._noise = MeasurementNoise(self.sensor, self.n, block=self._chunk)
        reading = q0
        if self.emulate_sensor:
            from ..simulation.sensor import MeasurementNoise, quantize
            reading = quantize(q0, self.sensor.quantization_step or 0.0)
            if self.sensor.noise_std_rad > 0:
                reading = reading + MeasurementNoise(self.sensor, self.n, block=1).sample(j0)[0]
        row = self._row(j0)
        from ..controllers.base import ReferenceSample
        r = self._ref[row]
        n, np_ = self.n, self.n * self.p
        s = self.trajectory.evaluate(np.array([2 * self.per_sample * j0 * self.spacing]))
        ref0 = ReferenceSample(np.asarray(t0, float), r[:n], s.qd[0], s.qdd[0], s.qddd[0],
                               r[n:n + np_].reshape(self.n, self.p))
        self._z[:] = np.asarray(self.controller.initial_state(ref0, reading), float)
        self._qm[:] = reading
        self._out[:] = 0.0
        self._next, self._start, self._flags, self._missed = j0, j0, 0, 0

    def step(self, t: float, q_measured) -> np.ndarray:
        """sat(τ_j), N·m, for the reading q_measured (rad) at the next sample instant t (s);
        hold it until the next tick. See the module docstring for late ticks and bad
        readings; the returned array is the controller's (copy it to keep it)."""
        if self._next is None:
            raise UsageError("step() before reset(t0, q0)")
        if self._flags & DIVERGED:
            raise TickError("the controller state is no longer finite; reset() it")
        j = self._tick_index(t, self._next)
        missed = j - self._next
        if missed:
            for k in range(self._next, j):
                self._advance(k, 0, self._dummy)
        q = np.asarray(q_measured, dtype=np.float64)    # the kernel's dtype, any strides
        if q.shape != (self.n,):
            raise ConfigError(f"q_measured has shape {q.shape}; expected ({self.n},)",
                              value=q.shape, valid=(self.n,))
        self._advance(j, 2 if self.emulate_sensor else 1, q)
        self._missed = missed
        return self._tau

    def _advance(self, j: int, read: int, q) -> None:
        """One `_sample_step` at sample j (read: 2 sensor model, 1 as given, 0 held)."""
        jj = j - self._start                         # samples since reset: noise, delay
        if self._noise is not None and jj % self._chunk == 0:
            self._noise.refill()                     # in sample order, as the simulator
            self._noise_view[:] = self._noise.values[:, 0]
        self._flags = self._step(self._ci, self._f, read, jj, self._row(j), q, self._ob,
                                 self._oo)
        self._next = j + 1

    def _tick_index(self, t: float, next_sample: int) -> int:
        """The sample index of tick t: `next_sample`, or (``missed="hold"``) a later one."""
        t = float(t)
        expect = next_sample * self.sample_period
        k = round((t - expect) / self.sample_period) if np.isfinite(t) else None
        if k is not None and abs(t - (next_sample + k) * self.sample_period) \
                <= self.clock_tolerance:
            if k == 0 or (k > 0 and self.missed_policy == "hold"):
                return next_sample + k
        what = ("a late tick: " + f"{k} sample(s) after the next one (missed='hold' runs "
                f"them with the reading held)" if k is not None and k > 0 else
                "not the next sample instant")
        raise TickError(f"t = {t!r} s is {what}; expected t = {expect:.9g} s ± "
                        f"{self.clock_tolerance:g} s (T_s = {self.sample_period:g} s)",
                        value=t, valid=expect)

    def _sample_index(self, t: float, name: str) -> int:
        t = float(t)
        j = round(t / self.sample_period) if np.isfinite(t) and t >= 0 else -1
        if j < 0 or abs(t - j * self.sample_period) > self.clock_tolerance:
            raise ConfigError(f"{name} = {t!r} s must be a whole number ≥ 0 of samples "
                              f"T_s = {self.sample_period:g} s", value=t)
        return int(j)

    def _vector(self, q, name: str) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n,):
            raise ConfigError(f"{name} has shape {q.shape}; expected ({self.n},)",
                              value=q.shape, valid=(self.n,))
        return q

    def _reading_ok(self, q: np.ndarray) -> bool:
        n = self.n
        return bool(np.all((q >= self._bounds[:n]) & (q <= self._bounds[n:])))

    # --- read-only views -----------------------------------------------------------------
    @property
    def status(self) -> TickStatus | None:
        """What the last tick did (None before the first)."""
        if self._next is None or self._next == self._start:
            return None
        f = self._flags
        return TickStatus(self._next - 1, not f & REFUSED, bool(f & SATURATED), self._missed,
                          bool(f & DIVERGED))

    @property
    def next_time(self) -> float | None:
        """t of the next tick, s (None before `reset`)."""
        return None if self._next is None else self._next * self.sample_period

    @property
    def tau_cmd(self) -> np.ndarray:
        """τ_j of the last tick before saturation, N·m (read-only view)."""
        return _readonly(self._out[:self.n])

    @property
    def tau_applied(self) -> np.ndarray:
        """sat(τ_j) of the last tick, N·m (read-only view)."""
        return _readonly(self._tau)

    @property
    def theta_hat(self) -> np.ndarray:
        """θ̂_j of the last tick (the fixed model's θ for ``oft_fixed_model``; read-only)."""
        return _readonly(self._out[self.n:self.n + self.p])

    @property
    def state(self) -> np.ndarray:
        """The controller state z = (x_c, z_θ) at the next tick (read-only view)."""
        return _readonly(self._z)

    @property
    def tick_state(self) -> np.ndarray:
        """z_j, the state the last tick computed τ_j from (the simulator logs this one)."""
        return _readonly(self._out[2 * self.n + self.p:])

    @property
    def filter_state(self) -> np.ndarray:
        """x_c, the velocity filter's state, rad, at the next tick (read-only view)."""
        return _readonly(self._z[:self.n])

    @property
    def reading(self) -> np.ndarray:
        """The reading the last tick used (held when refused), rad (read-only view)."""
        return _readonly(self._qm)

    # --- snapshot ------------------------------------------------------------------------
    def snapshot(self) -> OnlineSnapshot:
        """A copy of the whole tick state (z, held reading, delay line, clock, noise)."""
        return OnlineSnapshot(self._work.copy(), self._next, self._start, self._out.copy(),
                              (self._flags, self._missed), copy.deepcopy(self._noise))

    def restore(self, snap: OnlineSnapshot) -> None:
        """Go back to `snap` (taken from this controller); the next ticks repeat bit for bit."""
        if not isinstance(snap, OnlineSnapshot) or snap.work.shape != self._work.shape:
            raise UsageError(f"restore() needs a snapshot of this controller, got {snap!r:.60}")
        self._work[:] = snap.work
        self._prepared = None
        self._next, self._start = snap.next_sample, snap.start
        self._flags, self._missed = snap.flags
        self._out[:] = snap.out
        self._noise = copy.deepcopy(snap.noise)
        if self._noise is not None:
            self._noise_view[:] = self._noise.values[:, 0]


def _readonly(a: np.ndarray) -> np.ndarray:
    v = a.view()
    v.flags.writeable = False
    return v


def _choice(name: str, value, valid) -> None:
    if value not in valid:
        raise ConfigError(f"{name} = {value!r}; valid: {list(valid)}", where=name, value=value,
                          valid=list(valid))
