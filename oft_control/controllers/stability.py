"""The sampled-data stability bound of the OFT feedback loop (docs/theory.md §8, "The stability
bound of the sampled loop").

Linearised per joint about the trajectory (exact feedforward, the tanh's in their linear
range), the error q̃ = q_d − q of joint i obeys M q̃̈ = −τ_fb with

    τ_fb = K_ϑ ϑ + K_σ σ q̃,   ϑ = x_c + B q̃,   ẋ_c = −A ϑ,

i.e. M s³ + M A s² + (K_ϑ B + K_σ σ) s + K_σ σ A = 0 in continuous time. Sampled as the
simulator runs it (`simulation.sensor`): the reading is taken at t_k (d samples late), τ_k is
held over [t_k, t_k + T_s) and x_c flows over the period with the reading held — a zero-order
hold of plant and filter. This module builds that loop's transition matrix (the plant and an
optional actuator lag T_a τ̇_a = τ − τ_a discretised exactly by a matrix exponential) and
measures how far the feedback gains are from the loop's stability limit. M is the joint's
*effective* inertia 1/(M(q)⁻¹)_ii (what a torque on joint i alone accelerates, the other joints
free), its smallest value over the postures the trajectory visits (`effective_inertia`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError


@dataclass(frozen=True)
class SampledLoop:
    """The sampler a controller runs on.

    Attributes:
        period: sample period T_s, s (> 0).
        delay_samples: measurement delay d, whole samples (≥ 0).
        actuator_time_constant: T_a per joint, s, of a first-order actuator lag (None: none).
    """

    period: float
    delay_samples: int = 0
    actuator_time_constant: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.period) and self.period > 0):
            raise ConfigError(f"sample period {self.period!r} s must be > 0")
        if int(self.delay_samples) != self.delay_samples or self.delay_samples < 0:
            raise ConfigError(f"delay_samples = {self.delay_samples!r} must be a whole number ≥ 0")

    @classmethod
    def of(cls, sensor, actuator_time_constant=None) -> "SampledLoop | None":
        """The loop of a `SensorModel` (None in continuous time) and a plant's actuator lag."""
        if sensor.sample_rate_hz is None:
            return None
        lag = None if actuator_time_constant is None else tuple(
            float(v) for v in np.atleast_1d(actuator_time_constant))
        return cls(1.0 / sensor.sample_rate_hz, int(sensor.delay_samples), lag)

    def lag(self, joint: int) -> float | None:
        """T_a of `joint`, s (None without a lag; one value applies to every joint)."""
        if self.actuator_time_constant is None:
            return None
        lags = self.actuator_time_constant
        return float(lags[0] if len(lags) == 1 else lags[joint])


def loop_matrix(inertia: float, k_damping: float, k_stiffness: float, sigma: float,
                filter_pole: float, filter_gain: float, period: float, delay_samples: int = 0,
                lag: float | None = None) -> np.ndarray:
    """Transition matrix of one joint's linearised sampled loop over one period T_s.

    State (q̃, q̃̇, [τ_a,] x_c, y_{k−1}, …, y_{k−d}) with y the measured error; units rad,
    rad/s, N·m, rad. Inertia in kg·m² (kg for a prismatic joint), gains in N·m, σ in 1/rad,
    A in 1/s, B dimensionless, T_s and T_a in s.
    """
    return _JointLoop(inertia, sigma, filter_pole, filter_gain, period, delay_samples,
                      lag).matrix(k_damping, k_stiffness)


class _JointLoop:
    """One joint's sampled loop with its gain-independent parts computed once: the plant's
    zero-order-hold discretisation (a matrix exponential) and the filter's e^{−A T_s}."""

    def __init__(self, inertia: float, sigma: float, filter_pole: float, filter_gain: float,
                 period: float, delay_samples: int = 0, lag: float | None = None) -> None:
        # the plant x_p' = F x_p + G u with u the held feedback torque (M q̃̈ = −τ_a), under
        # zero-order hold: closed form for the double integrator, a matrix exponential with lag
        if lag is None:
            n_p = 2
            self.ad = np.array([[1.0, period], [0.0, 1.0]])
            self.bd = np.array([-period ** 2 / (2.0 * inertia), -period / inertia])
        else:
            from scipy.linalg import expm

            n_p = 3
            f = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0 / inertia], [0.0, 0.0, -1.0 / lag]])
            g = np.array([0.0, 0.0, 1.0 / lag])
            block = np.zeros((n_p + 1, n_p + 1))
            block[:n_p, :n_p], block[:n_p, n_p] = f * period, g * period
            phi = expm(block)
            self.ad, self.bd = phi[:n_p, :n_p], phi[:n_p, n_p]
        self.n_p = n_p
        self.a, self.sigma, self.filter_gain = np.exp(-filter_pole * period), sigma, filter_gain
        self.d = int(delay_samples)
        size = n_p + 1 + self.d
        self.i_x = n_p                                # index of x_c
        # the measured error y_k: q̃_k without delay, else the oldest slot of the delay line
        self.y = np.zeros(size)
        self.y[0 if self.d == 0 else n_p + self.d] = 1.0
        base = np.zeros((size, size))
        base[:n_p, :n_p] = self.ad
        base[self.i_x] = -(1.0 - self.a) * filter_gain * self.y
        base[self.i_x, self.i_x] += self.a
        if self.d:                                    # shift the line: q̃_k → slot 1, …
            base[self.i_x + 1, 0] = 1.0
            for j in range(2, self.d + 1):
                base[self.i_x + j, self.i_x + j - 1] = 1.0
        self.base = base

    def matrix(self, k_damping: float, k_stiffness: float) -> np.ndarray:
        """The transition matrix for gains K_ϑ, K_σ (N·m)."""
        u = k_damping * self.filter_gain * self.y + k_stiffness * self.sigma * self.y
        u[self.i_x] += k_damping
        m = self.base.copy()
        m[:self.n_p] += np.outer(self.bd, u)
        return m

    def stable(self, k_damping: float, k_stiffness: float) -> bool:
        """True when every eigenvalue of the loop lies strictly inside the unit circle."""
        return spectral_radius(self.matrix(k_damping, k_stiffness)) < 1.0


def spectral_radius(matrix: np.ndarray) -> float:
    """max |λ| of a square matrix (< 1: the sampled loop is stable)."""
    return float(np.max(np.abs(np.linalg.eigvals(matrix))))


def stability_factor(inertia: float, k_damping: float, k_stiffness: float, sigma: float,
                     filter_pole: float, filter_gain: float, loop: SampledLoop,
                     joint: int = 0, upper: float = 1e6, tolerance: float = 2e-3) -> float:
    """g*: the factor by which K_ϑ and K_σ of one joint can be multiplied together before its
    sampled loop loses stability (> 1: the given gains are stable; `upper` when it never does
    below that factor; 0 when even 1e-6 times the gains are unstable). A scan by factors of 2
    from 1, then bisection to the relative `tolerance`; the value returned is on the stable
    side (a lower bound within the tolerance)."""
    jl = _JointLoop(inertia, sigma, filter_pole, filter_gain, loop.period, loop.delay_samples,
                    loop.lag(joint))

    def stable(factor: float) -> bool:
        return jl.stable(factor * k_damping, factor * k_stiffness)

    if stable(1.0):
        lo = 1.0
        while stable(lo * 2.0):
            lo *= 2.0
            if lo >= upper:
                return float(upper)
        hi = lo * 2.0
    else:
        hi = 1.0
        while not stable(hi / 2.0):
            hi /= 2.0
            if hi < 1e-6:
                return 0.0
        lo = hi / 2.0
    while hi / lo > 1.0 + tolerance:
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return float(lo)


def effective_inertia(robot, trajectory, duration: float, samples: int = 201) -> np.ndarray:
    """min over the trajectory's postures of 1/(M(q_d(t))⁻¹)_ii per joint, kg·m² (kg for a
    prismatic joint): the inertia a torque on joint i alone meets when the other joints are
    free. `samples` postures evenly spaced over [0, duration] s; the robot's mass matrix
    includes its armature (Pinocchio's CRBA adds ``model.armature``)."""
    t = np.linspace(0.0, float(duration), int(samples))
    q = trajectory.evaluate(t).q
    out = np.full(robot.nv, np.inf)
    for qk in q:
        out = np.minimum(out, 1.0 / np.diag(np.linalg.inv(robot.mass_matrix(qk))))
    return out


def joint_stability_factors(gains, inertia, loop: SampledLoop) -> np.ndarray:
    """g* of every joint for validated OFT gains (per-joint arrays) on effective inertias
    `inertia` (kg·m²)."""
    return np.array([stability_factor(float(inertia[i]), float(gains.k_damping[i]),
                                      float(gains.k_stiffness[i]), float(gains.sigma),
                                      float(gains.filter_pole[i]), float(gains.filter_gain[i]),
                                      loop, joint=i)
                     for i in range(len(inertia))])
