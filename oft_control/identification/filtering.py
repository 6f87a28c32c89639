"""Velocities and accelerations from logged positions, and the parallel filter that both
sides of Y(q, q̇, q̈) θ = τ go through.

Two zero-phase Butterworth low-pass filters (order `order`, run forward and backward by
`scipy.signal.sosfiltfilt`: zero phase, gain 1/2 at the cut-off):

* the signal filter (`signal_cutoff_hz`, default 4 × `cutoff_hz`) on q (and q̇ when the log
  has it); q̇ and q̈ are second-order central differences (`numpy.gradient`) of the
  filtered q (of the filtered q̇ when logged);
* the parallel filter L (`cutoff_hz`) on τ and on every regressor column Y(q, q̇, q̈)
  (`FilteredLog.parallel`), so both sides of the equation see the same band (Gautier, 1997).
  The columns are nonlinear in q̇ (Coulomb tanh(q̇/ε), Coriolis): filtering the columns
  instead of evaluating them on heavily filtered signals keeps the sharp velocity reversals of
  Coulomb friction consistent with the filtered torque, and the noise the signal filter lets
  through enters q̈ linearly, where L removes it.

An unevenly sampled log is first interpolated onto a uniform grid at its median step (cubic
spline for q and q̇, linear for τ). `edge_samples` samples at each end, where the filters'
start-up transients live, are dropped by `FilteredLog.parallel` and `FilteredLog.kept`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from .log import TorqueLog

DEFAULT_CUTOFF_HZ = 5.0
"""Default cut-off of the parallel filter, Hz: well above an `oft excite` trajectory's highest
harmonic (0.5 Hz by default) and the `home` trajectory's (≈ 0.65 Hz), low enough that the
noise of q̈ (∝ cut-off^2.5) stays small (scripts/identify_panda.py: 5 Hz gave held-out errors
against the filtered τ about 3 × smaller than 10 Hz)."""
UNEVEN_TOLERANCE = 0.01
"""A log counts as uneven when a step differs from the median step by more than this fraction."""


@dataclass(frozen=True)
class FilteredLog:
    """A log on a uniform grid (full length, edges not yet dropped): t (N,) s; q, dq, ddq
    (N, n) rad, rad/s, rad/s² from the signal filter; tau (N, n) N·m through L; tau_raw the
    measured torque (interpolated when resampled); the filters, the grid step (s), whether
    the log was resampled and how many samples `kept` drops at each end."""

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    tau: np.ndarray
    tau_raw: np.ndarray
    cutoff_hz: float
    signal_cutoff_hz: float
    order: int
    step: float
    resampled: bool
    edge_samples: int

    def parallel(self, x: np.ndarray) -> np.ndarray:
        """L applied along the time axis (axis 0) of an array of N samples, edges dropped."""
        from scipy.signal import butter, sosfiltfilt

        sos = butter(self.order, self.cutoff_hz, fs=1.0 / self.step, output="sos")
        return self.kept(sosfiltfilt(sos, x, axis=0))

    def kept(self, x: np.ndarray) -> np.ndarray:
        """x without the `edge_samples` first and last samples."""
        return x[self.edge_samples:x.shape[0] - self.edge_samples]

    def describe(self) -> str:
        """One line for the report: what was done to the log."""
        text = (f"q̇, q̈ by central differences of q low-passed at {self.signal_cutoff_hz:g} Hz; "
                f"τ and the regressor columns low-passed at {self.cutoff_hz:g} Hz (Butterworth "
                f"order {self.order}, zero phase) at {1 / self.step:.4g} Hz")
        if self.resampled:
            text += "; uneven log interpolated onto a uniform grid"
        return text + f"; {self.edge_samples} samples dropped at each end"


def filter_log(log: TorqueLog, cutoff_hz: float = DEFAULT_CUTOFF_HZ,
               signal_cutoff_hz: float | None = None, order: int = 4) -> FilteredLog:
    """q, q̇, q̈ and L τ of `log`, filtered as the module docstring says."""
    from scipy.signal import butter, sosfiltfilt

    t, q, dq, tau, resampled = _uniform(log)
    step = float(t[1] - t[0])
    nyquist = 0.5 / step
    signal_cutoff_hz = min(4.0 * cutoff_hz, 0.8 * nyquist) if signal_cutoff_hz is None \
        else signal_cutoff_hz
    for flag, value in (("--cutoff", cutoff_hz), ("--signal-cutoff", signal_cutoff_hz)):
        if not (math.isfinite(value) and 0 < value < 0.9 * nyquist):
            raise ConfigError(f"filter cut-off {value!r} Hz must be > 0 and below 0.9 × the "
                              f"Nyquist frequency {nyquist:.4g} Hz of this log",
                              where=flag, value=value, valid=(0, 0.9 * nyquist))
    edge = int(math.ceil(3.0 / (cutoff_hz * step)))
    if t.size <= 4 * edge + 20:
        raise ConfigError(f"the log has {t.size} samples; a {cutoff_hz:g} Hz filter at "
                          f"{1 / step:.4g} Hz needs more than {4 * edge + 20} (raise the "
                          f"cut-off or log longer)", where="--cutoff", value=cutoff_hz)
    signal = butter(order, signal_cutoff_hz, fs=1.0 / step, output="sos")
    q_f = sosfiltfilt(signal, q, axis=0)
    dq_f = sosfiltfilt(signal, dq, axis=0) if dq is not None else np.gradient(q_f, step, axis=0)
    ddq_f = np.gradient(dq_f, step, axis=0)
    parallel = butter(order, cutoff_hz, fs=1.0 / step, output="sos")
    return FilteredLog(t, q_f, dq_f, ddq_f, sosfiltfilt(parallel, tau, axis=0), tau,
                       float(cutoff_hz), float(signal_cutoff_hz), int(order), step, resampled,
                       edge)


def _uniform(log: TorqueLog):
    """(t, q, dq or None, τ, resampled) on a uniform grid at the median step."""
    t = log.t
    steps = np.diff(t)
    h = float(np.median(steps))
    if np.max(np.abs(steps - h)) <= UNEVEN_TOLERANCE * h:
        return t, log.q, log.dq, log.tau, False
    from scipy.interpolate import CubicSpline

    grid = t[0] + h * np.arange(int(np.floor((t[-1] - t[0]) / h)) + 1)
    q = CubicSpline(t, log.q, axis=0)(grid)
    dq = None if log.dq is None else CubicSpline(t, log.dq, axis=0)(grid)
    tau = np.column_stack([np.interp(grid, t, log.tau[:, j]) for j in range(log.tau.shape[1])])
    return grid, q, dq, tau, True
