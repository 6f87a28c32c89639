"""`identify`: a log → filtered signals → stacked regressor → least squares and the
consistent fit on the first part of the log → torque prediction errors on the held-out rest.

Held-out validation: the log is split in time at t_0 + (1 − holdout)·T; both fits see only
the samples before the split (the filter runs over the whole log once, so a few samples
around the split share their filter window). The prediction error is reported per joint as
an RMS over the held-out samples, for the catalogue URDF (θ of the URDF, no friction), the
catalogue URDF + a friction preset (when one is named), the least-squares fit, the consistent
fit and, when the plant's θ is known (a simulated log), the true θ — the floor that the
signal processing leaves — in two norms:

* against the measured τ (noise included), predicted as L Y_rb θ_rb + Y_f θ_f: the rigid-body
  (and armature) columns through the parallel filter L (they carry q̈, whose noise above L's
  band is larger than the torque it would explain), the friction columns on the signal
  filter's q̇ without L (q̇ is well resolved there, and Coulomb friction's sharp reversals
  are real torque content above L's band that these columns model);
* against τ through L, predicted as L Y θ (the equation the fits solve).

With the true θ the error in the norm the held-out torque sees is reported too:
RMS(L Y (θ̂ − θ)) / RMS(L Y θ) per joint.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError
from ..model.robot import Robot
from .estimation import (
    DEFAULT_REGULARISATION,
    POOR_EXCITATION_PCT,
    ConsistentFit,
    LeastSquares,
    consistent_fit,
    least_squares_fit,
)
from .filtering import DEFAULT_CUTOFF_HZ, FilteredLog, filter_log
from .log import TorqueLog
from .model import DEFAULT_FRICTION_COLUMNS, IdentificationModel

log = logging.getLogger(__name__)

MAX_WORKING_BYTES = 8e9
"""Largest working memory `identify` takes for the stacked regressor and its copies, bytes
(a 20 s, 1 kHz Panda log with armature needs about 0.3 GB)."""


@dataclass(frozen=True)
class IdentifyOptions:
    """Settings of `identify`.

    Attributes:
        cutoff_hz: cut-off of the parallel filter on τ and the regressor, Hz.
        signal_cutoff_hz: cut-off of the filter on q before differentiation, Hz (None:
            4 × cutoff_hz).  filter_order: Butterworth order (zero phase).
        holdout: fraction of the log (at its end, in time) held out for validation, 0 < h < 1.
        friction: friction column blocks (``viscous``, ``coulomb``, ``offset``).
        armature: identify rotor inertias.  coulomb_smoothing: ε of tanh(q̇/ε), rad/s.
        regularisation: λ of the consistent fit, (N·m)².
        poor_excitation_pct: relative standard deviation (%) above which a parameter is
            reported as poorly excited.
        compare_friction: a friction preset added to the catalogue URDF as a further
            reference row (e.g. ``panda_sigmoid``), or None.
    """

    cutoff_hz: float = DEFAULT_CUTOFF_HZ
    signal_cutoff_hz: float | None = None
    filter_order: int = 4
    holdout: float = 0.3
    friction: tuple[str, ...] = DEFAULT_FRICTION_COLUMNS
    armature: bool = False
    coulomb_smoothing: float = 0.01
    regularisation: float = DEFAULT_REGULARISATION
    poor_excitation_pct: float = POOR_EXCITATION_PCT
    compare_friction: str | None = None

    def __post_init__(self) -> None:
        if not 0 < self.holdout < 1:
            raise ConfigError(f"holdout = {self.holdout!r} must be a fraction in (0, 1), e.g. "
                              f"0.3 (the last 30 % of the log)", where="--holdout",
                              value=self.holdout, valid=(0, 1))
        if not (np.isfinite(self.regularisation) and self.regularisation >= 0):
            raise ConfigError(f"regularisation λ = {self.regularisation!r} (N·m)² must be a "
                              f"finite number ≥ 0", where="--regularisation",
                              value=self.regularisation)


@dataclass
class Identification:
    """What `identify` found; `report.format_report` prints it. `predictions` (N·m) are of the
    measured held-out τ, `predictions_filtered` of τ through L (module docstring), by row name;
    `rms` and `rms_filtered` their RMS errors per joint."""

    robot: Robot
    model: IdentificationModel
    options: IdentifyOptions
    filtered: FilteredLog
    split: int
    least_squares: LeastSquares
    consistent: ConsistentFit
    catalogue_theta: np.ndarray
    rms: dict[str, np.ndarray]
    rms_filtered: dict[str, np.ndarray]
    predictions: dict[str, np.ndarray]
    log_summary: dict
    timings: dict[str, float] = field(default_factory=dict)
    true_theta: np.ndarray | None = None
    truth_error: dict[str, np.ndarray] | None = None
    predictions_filtered: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def poorly_excited(self) -> list[str]:
        """Names of the poorly excited parameters (relative std above the threshold)."""
        idx = self.least_squares.poorly_excited(self.options.poor_excitation_pct)
        return [self.model.parameter_names[i] for i in idx]

    def identified_robot(self) -> Robot:
        """The robot with the consistent fit's link inertias (armature left out: `armature`)."""
        n_pi = 10 * self.robot.num_bodies
        return self.robot.with_parameters(self.consistent.full_parameters[:n_pi])

    def identified_armature(self) -> np.ndarray | None:
        """J_m of the consistent fit, kg·m² (None when not identified)."""
        if not self.model.armature:
            return None
        return self.consistent.full_parameters[10 * self.robot.num_bodies:].copy()

    def folded_armature(self) -> list[str]:
        """Joints whose J_m is not a base parameter of its own (the data cannot tell it
        from a link inertia)."""
        if not self.model.armature:
            return []
        start = 10 * self.robot.num_bodies
        own = set(int(i) for i in self.model.base.independent)
        return [j for k, j in enumerate(self.robot.joint_names) if start + k not in own]

    def identified_friction(self):
        """The consistent fit's viscous + Coulomb friction (`JointFriction`) or None."""
        return self.model.friction_of(self.consistent.theta)

    def held_out(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t (s), measured τ, τ through L (N·m)) of the held-out samples."""
        f = self.filtered
        return (f.kept(f.t)[self.split:], f.kept(f.tau_raw)[self.split:],
                f.kept(f.tau)[self.split:])


def identify(log_: TorqueLog, robot: Robot, options: IdentifyOptions = IdentifyOptions(),
             true_theta: np.ndarray | None = None) -> Identification:
    """Identify `robot`'s base parameters and friction from `log_` (module docstring).

    Args:
        log_: a checked log whose joints are `robot`'s.
        robot: the catalogue model (kinematics; its inertias are the prior and a reference).
        options: filter, split, model and fit settings.
        true_theta: θ of the plant when known (simulated logs), kept for the report.
    """
    from ..blas_threads import one_blas_thread

    # Small dense algebra: BLAS threads only contend (on a loaded machine the consistent fit
    # took 3-4 × longer with 2 threads).
    return one_blas_thread(_identify)(log_, robot, options, true_theta)


def _identify(log_: TorqueLog, robot: Robot, options: IdentifyOptions,
              true_theta: np.ndarray | None) -> Identification:
    if tuple(log_.joint_names) != tuple(robot.joint_names):
        raise ConfigError(f"the log's joints {list(log_.joint_names)} are not {robot.name}'s "
                          f"{robot.joint_names}")
    preset = None
    if options.compare_friction:                 # checked before any work
        from ..model.friction import friction_preset
        preset = friction_preset(options.compare_friction)
        if preset.num_joints != robot.nv:
            raise ConfigError(f"friction preset {options.compare_friction!r} has "
                              f"{preset.num_joints} joints; {robot.name} has {robot.nv}",
                              where="--compare-friction")
    timings: dict[str, float] = {}
    mark = time.perf_counter()
    filtered = filter_log(log_, options.cutoff_hz, options.signal_cutoff_hz,
                          options.filter_order)
    t = filtered.kept(filtered.t)
    timings["filter"] = time.perf_counter() - mark
    t_split = t[0] + (1 - options.holdout) * (t[-1] - t[0])
    split = int(np.searchsorted(t, t_split))
    if split < 10 or t.size - split < 10:
        raise ConfigError(f"holdout {options.holdout} leaves {split} fit and "
                          f"{t.size - split} held-out samples; both need ≥ 10",
                          where="--holdout", value=options.holdout)
    mark = time.perf_counter()
    model = IdentificationModel(robot, options.friction, options.armature,
                                options.coulomb_smoothing)
    need = 4 * filtered.t.size * robot.nv * model.num_parameters * 8
    if need > MAX_WORKING_BYTES:
        raise ConfigError(f"the log's {filtered.t.size} samples × {robot.nv} joints × "
                          f"{model.num_parameters} parameters need about {need / 1e9:.3g} GB "
                          f"of working memory, more than {MAX_WORKING_BYTES / 1e9:.3g} GB: "
                          f"identify a shorter part of the log, or decimate it",
                          value=filtered.t.size)
    columns = model.matrix(filtered.q, filtered.dq, filtered.ddq)                # (T, n, p)
    y = filtered.parallel(columns)
    # q̇ only: not through L; a copy, so that the whole (T, n, p) stack can go
    friction_columns = np.ascontiguousarray(filtered.kept(columns[..., model.num_base:]))
    del columns
    timings["regressor"] = time.perf_counter() - mark
    tau, tau_raw = filtered.kept(filtered.tau), filtered.kept(filtered.tau_raw)
    p = model.num_parameters
    fit_w, fit_tau = y[:split].reshape(-1, p), tau[:split].reshape(-1)
    from .model import Stacked
    stacked = Stacked(fit_w, fit_tau, robot.nv)
    mark = time.perf_counter()
    ols = least_squares_fit(stacked)
    timings["least_squares"] = time.perf_counter() - mark
    mark = time.perf_counter()
    prior = model.full_parameters(robot)
    fit = consistent_fit(model, stacked, prior, ols.theta, options.regularisation)
    timings["consistent_fit"] = time.perf_counter() - mark
    catalogue = model.theta(robot)
    held, b = y[split:], model.num_base
    rigid, friction_held = held[..., :b], friction_columns[split:]
    thetas = {"catalogue URDF": catalogue, "least squares": ols.theta,
              "consistent fit": fit.theta}
    if true_theta is not None:
        thetas["true θ"] = np.asarray(true_theta, float)
    predictions_filtered = {k: held @ v for k, v in thetas.items()}
    predictions = {k: rigid @ v[:b] + friction_held @ v[b:] for k, v in thetas.items()}
    if preset is not None:
        name = f"catalogue URDF + {options.compare_friction}"
        preset_torque = preset.torque(filtered.dq)
        predictions_filtered[name] = (predictions_filtered["catalogue URDF"]
                                      + filtered.parallel(preset_torque)[split:])
        predictions[name] = predictions["catalogue URDF"] + filtered.kept(preset_torque)[split:]
    order = ["catalogue URDF", f"catalogue URDF + {options.compare_friction}",
             "least squares", "consistent fit", "true θ"]
    predictions = {k: predictions[k] for k in order if k in predictions}
    predictions_filtered = {k: predictions_filtered[k] for k in predictions}
    truth_error = None
    if true_theta is not None:
        true_tau = predictions_filtered["true θ"]
        truth_error = {k: _rms(v - true_tau) / _rms(true_tau).clip(1e-12)
                       for k, v in predictions_filtered.items() if k != "true θ"}
    rms = {k: _rms(tau_raw[split:] - v) for k, v in predictions.items()}
    rms_f = {k: _rms(tau[split:] - v) for k, v in predictions_filtered.items()}
    summary = {"source": log_.source, "samples": log_.num_samples,
               "duration_s": log_.duration, "sample_rate_hz": log_.sample_rate(),
               "velocities_logged": log_.dq is not None,
               "ignored_columns": list(log_.ignored_columns)}
    return Identification(robot, model, options, filtered, split, ols, fit, catalogue, rms,
                          rms_f, predictions, summary, timings, true_theta, truth_error,
                          predictions_filtered)


def _rms(error: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(np.square(error), axis=0))
