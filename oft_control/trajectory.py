"""Desired joint trajectories with analytic derivatives to third order, vectorised over t.

The paper's family: q_d,i(t) = b_i + s_i(t) Σ_k c_ik sin(ω_ik t) with the smooth start
s_i(t) = 1 − exp(−α_i t³), so the trajectory starts at rest (q̇_d(0) = q̈_d(0) = 0).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .errors import ConfigError

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrajectorySample:
    """Desired position (rad), velocity (rad/s), acceleration (rad/s²) and jerk (rad/s³).

    Each array has shape (n,) for a scalar time or (len(t), n) for a time array.
    """

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    qddd: np.ndarray


class DesiredTrajectory(Protocol):
    """What a desired trajectory offers the controllers, the regressor and the checks: the
    multi-sines here and the fitted user trajectories (`trajectory_file.SplineTrajectory`)."""

    name: str

    @property
    def num_joints(self) -> int:
        """Number of joints n."""

    @property
    def offset(self) -> np.ndarray:
        """A representative posture, rad (n,): where margin-sized gains take M_ii."""

    def evaluate(self, t) -> TrajectorySample:
        """q_d and its first three time derivatives at time(s) t (s)."""

    def to_dict(self) -> dict:
        """A JSON-ready description that identifies the trajectory (the regressor's memo key)."""


@dataclass(frozen=True)
class MultiSineTrajectory:
    """b + (1 − exp(−α t³)) Σ_k c_k sin(ω_k t), per joint.

    Attributes:
        name: label used in results and the CLI.
        offset: b, rad, shape (n,).
        amplitudes: c, rad, shape (n, K) (pad with zeros when joints have fewer terms).
        frequencies: ω, rad/s, shape (n, K).
        ramp_rate: α of the smooth start, 1/s³, shape (n,), > 0.
    """

    name: str
    offset: np.ndarray
    amplitudes: np.ndarray
    frequencies: np.ndarray
    ramp_rate: np.ndarray

    def __post_init__(self) -> None:
        for attr in ("offset", "amplitudes", "frequencies", "ramp_rate"):
            object.__setattr__(self, attr, np.asarray(getattr(self, attr), dtype=float))
        n = self.offset.shape[0]
        if self.offset.ndim != 1 or self.amplitudes.shape != self.frequencies.shape \
                or self.amplitudes.ndim != 2 or self.amplitudes.shape[0] != n \
                or self.ramp_rate.shape != (n,):
            raise ConfigError(
                f"trajectory {self.name!r}: offset needs shape (n,), amplitudes and frequencies "
                f"(n, K), ramp_rate (n,); got {self.offset.shape}, {self.amplitudes.shape}, "
                f"{self.frequencies.shape}, {self.ramp_rate.shape}")
        for attr in ("offset", "amplitudes", "frequencies"):
            if not np.all(np.isfinite(getattr(self, attr))):
                raise ConfigError(f"trajectory {self.name!r}: {attr} "
                                  f"{getattr(self, attr).tolist()} must hold finite numbers")
        if np.any(self.ramp_rate <= 0) or not np.all(np.isfinite(self.ramp_rate)):
            raise ConfigError(f"trajectory {self.name!r}: ramp_rate {self.ramp_rate} must be > 0")

    @property
    def num_joints(self) -> int:
        """Number of joints n."""
        return self.offset.shape[0]

    def evaluate(self, t) -> TrajectorySample:
        """Position and its first three time derivatives at time(s) t (s)."""
        t_arr = np.asarray(t, dtype=float)
        tt = np.atleast_1d(t_arr)[:, None]                      # (T, 1)
        alpha = self.ramp_rate[None, :]                         # (1, n)
        e = np.exp(-alpha * tt ** 3)
        s0 = 1.0 - e
        s1 = 3 * alpha * tt ** 2 * e
        s2 = (6 * alpha * tt - 9 * alpha ** 2 * tt ** 4) * e
        s3 = (6 * alpha - 54 * alpha ** 2 * tt ** 3 + 27 * alpha ** 3 * tt ** 6) * e
        phase = self.frequencies[None] * tt[:, :, None]          # (T, n, K)
        c, w = self.amplitudes[None], self.frequencies[None]
        sin, cos = np.sin(phase), np.cos(phase)
        f0 = (c * sin).sum(-1)
        f1 = (c * w * cos).sum(-1)
        f2 = -(c * w ** 2 * sin).sum(-1)
        f3 = -(c * w ** 3 * cos).sum(-1)
        q = self.offset + s0 * f0
        qd = s1 * f0 + s0 * f1
        qdd = s2 * f0 + 2 * s1 * f1 + s0 * f2
        qddd = s3 * f0 + 3 * s2 * f1 + 3 * s1 * f2 + s0 * f3
        if t_arr.ndim == 0:
            return TrajectorySample(q[0], qd[0], qdd[0], qddd[0])
        return TrajectorySample(q, qd, qdd, qddd)

    def to_dict(self) -> dict:
        """A JSON-ready description (reproduces the trajectory with `from_dict`)."""
        return {"type": "multisine", "name": self.name, "offset": self.offset.tolist(),
                "amplitudes": self.amplitudes.tolist(), "frequencies": self.frequencies.tolist(),
                "ramp_rate": self.ramp_rate.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> "MultiSineTrajectory":
        """Inverse of `to_dict`."""
        return cls(d["name"], d["offset"], d["amplitudes"], d["frequencies"], d["ramp_rate"])


_PI = np.pi
PAPER_TRAJECTORIES: dict[str, MultiSineTrajectory] = {
    "T1": MultiSineTrajectory("T1", np.array([_PI / 3, _PI / 6]),
                              np.array([[_PI / 12], [-_PI / 24]]),
                              np.array([[2.0], [2.0]]), np.array([2.0, 2.0])),
    "T2": MultiSineTrajectory("T2", np.array([_PI / 4, _PI / 3]), np.array([[_PI / 9], [_PI / 6]]),
                              np.array([[2.0], [1.5]]), np.array([2.0, 1.8])),
    "T3": MultiSineTrajectory("T3", np.array([_PI / 3, _PI / 6]),
                              np.array([[_PI / 16, _PI / 48], [-_PI / 32, _PI / 48]]),
                              np.array([[2.0, 4.0], [2.0, 3.0]]), np.array([2.0, 2.0])),
}
"""The two-link trajectories of docs/theory.md §5 (T2 is infeasible under (150, 15) N·m)."""


def paper_trajectory(name: str) -> MultiSineTrajectory:
    """One of the two-link reference trajectories T1, T2, T3."""
    try:
        return PAPER_TRAJECTORIES[name]
    except KeyError:
        raise ConfigError(f"unknown trajectory {name!r}; valid: {sorted(PAPER_TRAJECTORIES)}") from None


HOME_TRAJECTORY_NAME = "home"


def home_trajectory(home, lower, upper, amplitude: float = 0.2, frequency: float = 1.0,
                    ramp_rate: float = 2.0, margin: float = 0.05,
                    name: str = HOME_TRAJECTORY_NAME, joint_names=None,
                    requested: bool = True) -> MultiSineTrajectory:
    """A smooth default trajectory for an n-joint arm: two sines per joint around `home`.

    q_d,i = b_i + (1 − exp(−α t³)) (0.7 A_i sin(ω_i t) + 0.3 A_i sin(2.1 ω_i t)) with
    ω_i = `frequency` · (1 + 0.15 i) rad/s (different per joint, so every joint moves and the
    parameters are excited), α = `ramp_rate`. It stays inside the limits: the offset b is
    `home` moved at least `margin` (rad) + A_i inside [lower, upper], and A_i ≤ `amplitude`
    is reduced on joints whose range is too small. Unbounded joints (|limit| > 1e3) keep A.

    Args:
        home (array_like): home posture, rad (n,).
        lower (array_like): lower joint position limits, rad (n,).
        upper (array_like): upper joint position limits, rad (n,).
        amplitude: A, rad, > 0.
        frequency: ω of joint 1, rad/s, > 0.
        ramp_rate: α of the smooth start, 1/s³.
        margin: distance kept from the limits, rad.
        joint_names (list[str] | None): names of the joints in messages (default ``joint 1``,
            …).
        requested: `home` and `amplitude` are the user's: a reduced amplitude or a moved
            home posture is a warning (else, for defaults, an info message), naming the joint.
    """
    home = np.asarray(home, dtype=float).ravel()
    lo = np.asarray(lower, dtype=float).ravel()
    hi = np.asarray(upper, dtype=float).ravel()
    n = home.size
    if lo.shape != (n,) or hi.shape != (n,):
        raise ConfigError(f"home has {n} values but the limits have {lo.size} and {hi.size}")
    for label, value in (("amplitude", amplitude), ("frequency", frequency),
                         ("ramp_rate", ramp_rate)):
        if not np.isfinite(value) or value <= 0:
            raise ConfigError(f"home trajectory: {label} = {value!r} must be a finite number > 0")
    if np.any(hi <= lo):
        bad = np.flatnonzero(hi <= lo)
        raise ConfigError(f"home trajectory: joints {bad.tolist()} have upper ≤ lower limit")
    bounded_lo = np.where(np.abs(lo) < 1e3, lo, -np.inf)
    bounded_hi = np.where(np.abs(hi) < 1e3, hi, np.inf)
    half_room = np.where(np.isfinite(bounded_hi - bounded_lo),
                         0.5 * (bounded_hi - bounded_lo) - margin, np.inf)
    amp = np.minimum(amplitude, np.maximum(half_room, 0.0))
    if np.any(amp <= 0):
        bad = np.flatnonzero(amp <= 0)
        raise ConfigError(f"home trajectory: joints {bad.tolist()} have a range of "
                          f"{(hi - lo)[bad].round(4).tolist()} rad, too small for a margin of "
                          f"{margin} rad")
    offset = np.clip(home, bounded_lo + margin + amp, bounded_hi - margin - amp)
    _report_changes(amplitude, amp, home, offset, margin, joint_names, requested)
    omega = frequency * (1.0 + 0.15 * np.arange(n))
    amplitudes = np.stack([0.7 * amp, 0.3 * amp], axis=1)
    frequencies = np.stack([omega, 2.1 * omega], axis=1)
    return MultiSineTrajectory(name, offset, amplitudes, frequencies, np.full(n, ramp_rate))


def _report_changes(amplitude: float, amp: np.ndarray, home: np.ndarray, offset: np.ndarray,
                    margin: float, joint_names, requested: bool) -> None:
    """Say which joints got a smaller amplitude or a moved home posture (never silently)."""
    names = list(joint_names) if joint_names is not None else \
        [f"joint {i + 1}" for i in range(home.size)]
    notes = [f"{names[i]}: amplitude {amplitude:g} rad reduced to {amp[i]:.4g} rad (its range "
             f"leaves {amp[i]:.4g} rad each side with a {margin:g} rad margin)"
             for i in np.flatnonzero(amp < amplitude)]
    notes += [f"{names[i]}: home {home[i]:.4g} rad moved to {offset[i]:.4g} rad (to keep the "
              f"amplitude {amp[i]:.4g} rad and the {margin:g} rad margin inside its limits)"
              for i in np.flatnonzero(np.abs(offset - home) > 1e-12)]
    if notes:
        (log.warning if requested else log.info)("home trajectory: %s", "; ".join(notes))
