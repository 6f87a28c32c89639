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

import functools
from dataclasses import dataclass

import numpy as np

from ..blas_threads import one_blas_thread
from ..errors import ConfigError
from .bound_cache import remembered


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

    return _bisect_factor(stable, upper, tolerance)


@dataclass(frozen=True)
class ArmPostures:
    """The postures a trajectory visits, as the sampled loop sees them.

    Attributes:
        times: instants t, s, (P,).
        inverse_inertia: M(q_d(t))⁻¹, 1/(kg·m²), (P, n, n), armature included.
        regressor: Y_d(t) of the controller's regressor, (P, n, p), or None (a law without
            adaptation): the adaptive law's θ̂ = Γ(Y_dᵀ q̃ + z) feeds Y_d Γ Y_dᵀ q̃ straight
            back, a stiffness of its own.
    """

    times: np.ndarray
    inverse_inertia: np.ndarray
    regressor: np.ndarray | None = None

    @classmethod
    def along(cls, robot, trajectory, duration: float, samples: int = 201,
              regressor=None) -> "ArmPostures":
        """`samples` postures evenly spaced over [0, duration] s of `trajectory` on `robot`
        (its mass matrix includes its armature: Pinocchio's CRBA adds ``model.armature``),
        with Y_d of `regressor` (None: no adaptation stiffness)."""
        t = np.linspace(0.0, float(duration), int(samples))
        ref = trajectory.evaluate(t)
        m_inv = np.array([np.linalg.inv(robot.mass_matrix(qk)) for qk in ref.q])
        y = None if regressor is None else np.array(
            [regressor.matrix(q, v, a) for q, v, a in zip(ref.q, ref.qd, ref.qdd)])
        return cls(t, m_inv, y)

    def with_regressor(self, regressor, trajectory) -> "ArmPostures":
        """The same postures with Y_d of `regressor` along `trajectory` at `times`."""
        ref = trajectory.evaluate(self.times)
        y = np.array([regressor.matrix(q, v, a) for q, v, a in zip(ref.q, ref.qd, ref.qdd)])
        return ArmPostures(self.times, self.inverse_inertia, y)

    @property
    def effective_inertia(self) -> np.ndarray:
        """min over the postures of 1/(M⁻¹)_ii per joint, kg·m²."""
        return 1.0 / np.max(np.diagonal(self.inverse_inertia, axis1=1, axis2=2), axis=0)

    def adaptation_stiffness(self, adaptation_gain) -> np.ndarray | None:
        """K_Γ = Y_d Γ Y_dᵀ at every posture, N·m/rad, (P, n, n) (None without a regressor
        or when Γ has another length than its columns)."""
        if self.regressor is None:
            return None
        gamma = np.atleast_1d(np.asarray(adaptation_gain, float))
        p = self.regressor.shape[2]
        if gamma.size == 1:
            gamma = np.full(p, gamma[0])
        if gamma.shape != (p,):
            return None
        return np.einsum("tip,p,tjp->tij", self.regressor, gamma, self.regressor)

    @one_blas_thread
    def fastest_mode(self, weight, adaptation_gain=None):
        """The fastest linearised mode over the postures: (λ = ω², 1/s², posture index, joint
        shares, parameter shares or None) of (W + K_Γ) v = λ M v, W = diag(weight) (N·m/rad:
        K_ϑ B + K_σ σ per joint). With vᵀMv = 1, λ = Σ_j W_j v_j² + Σ_k Γ_k (Y_kᵀ v)²: the
        shares are those terms over λ, joints then parameters."""
        w = np.asarray(weight, float)
        k_adapt = None if adaptation_gain is None else self.adaptation_stiffness(adaptation_gain)
        stiff = np.zeros_like(self.inverse_inertia) + np.diag(w)
        if k_adapt is not None:
            stiff = stiff + k_adapt
        lam = np.max(np.linalg.eigvals(self.inverse_inertia @ stiff).real, axis=1)
        k = int(np.argmax(lam))
        from scipy.linalg import eigh

        vals, vecs = eigh(stiff[k], np.linalg.inv(self.inverse_inertia[k]))
        v = vecs[:, -1]
        joint = w * v ** 2
        param = None
        if k_adapt is not None:
            gamma = np.broadcast_to(np.asarray(adaptation_gain, float),
                                    (self.regressor.shape[2],))
            param = gamma * (self.regressor[k].T @ v) ** 2
        total = float(vals[-1])
        return (total, k, joint / total, None if param is None else param / total)


def effective_inertia(robot, trajectory, duration: float, samples: int = 201) -> np.ndarray:
    """min over the trajectory's postures of 1/(M(q_d(t))⁻¹)_ii per joint, kg·m² (kg for a
    prismatic joint): the inertia a torque on joint i alone meets when the other joints are
    free (`ArmPostures.along` for the postures)."""
    return ArmPostures.along(robot, trajectory, duration, samples).effective_inertia


def arm_loop_matrix(m_inv: np.ndarray, k_damping, k_stiffness, sigma: float, filter_pole,
                    filter_gain, loop: SampledLoop, k_adapt: np.ndarray | None = None,
                    xi: float | None = None) -> np.ndarray:
    """Transition matrix over one period of the whole arm's linearised sampled loop at one
    posture: M q̃̈ = −τ_fb couples the joints through M⁻¹ (`m_inv`, (n, n), 1/(kg·m²)); each
    joint has its own filter, gains (N·m, (n,)) and optional actuator lag; `k_adapt`, the
    adaptive law's Y_d Γ Y_dᵀ (N·m/rad, (n, n)), adds to the held feedback. With `xi` (ξ, the
    update law's gain) the rest of the adaptive law is in the loop too (Y_d frozen at the
    posture): w = Y_d Γ z − Y_d θ adds to the torque and flows as ẇ = −ξ K_Γ (ϑ − σ y) over
    the period (docs/theory.md §8). State (q̃, q̃̇, [τ_a,] x_c, the delay line[, w]), n values
    each."""
    n = m_inv.shape[0]
    kd, ks = np.broadcast_to(k_damping, (n,)), np.broadcast_to(k_stiffness, (n,))
    a_f, b_f = np.broadcast_to(filter_pole, (n,)), np.broadcast_to(filter_gain, (n,))
    t_s, d, eye, zero = loop.period, int(loop.delay_samples), np.eye(n), np.zeros((n, n))
    if loop.actuator_time_constant is None:
        n_p = 2
        ad = np.block([[eye, t_s * eye], [zero, eye]])
        bd = np.vstack([-0.5 * t_s ** 2 * m_inv, -t_s * m_inv])
    else:
        from scipy.linalg import expm

        n_p = 3
        inv_lag = np.diag(1.0 / np.array([loop.lag(i) for i in range(n)]))
        f = np.block([[zero, eye, zero], [zero, zero, -m_inv], [zero, zero, -inv_lag]])
        block = np.zeros((4 * n, 4 * n))
        block[:3 * n, :3 * n], block[:3 * n, 3 * n:] = f * t_s, np.vstack([zero, zero,
                                                                        inv_lag]) * t_s
        phi = expm(block)
        ad, bd = phi[:3 * n, :3 * n], phi[:3 * n, 3 * n:]
    basis = np.zeros((n, 0))
    if k_adapt is not None and xi is not None:
        # w stays in the range of K_Γ = range(Y_d): its coordinates r in an orthonormal basis
        # U of that range (directions Y_d cannot move are no state: they would stay at 1)
        vals, vecs = np.linalg.eigh(0.5 * (k_adapt + k_adapt.T))
        basis = vecs[:, vals > 1e-12 * max(float(vals.max()), 1e-300)]
    rank = basis.shape[1]
    size = (n_p + 1 + d) * n + rank
    i_x, i_w = n_p * n, (n_p + 1 + d) * n
    y = np.zeros((n, size))                      # the measured error: q̃_k, or slot d of the line
    y[np.arange(n), (0 if d == 0 else i_x + d * n) + np.arange(n)] = 1.0
    x_rows = np.zeros((n, size))
    x_rows[np.arange(n), i_x + np.arange(n)] = 1.0
    u = (kd * b_f + ks * sigma)[:, None] * y + kd[:, None] * x_rows
    if k_adapt is not None:
        u = u + k_adapt @ y
    if rank:
        u[:, i_w:] = basis
    m = np.zeros((size, size))
    m[:n_p * n, :n_p * n] = ad
    m[:n_p * n] += bd @ u
    decay = np.exp(-a_f * t_s)
    m[i_x:i_x + n] = decay[:, None] * x_rows - ((1.0 - decay) * b_f)[:, None] * y
    for j in range(d):                            # slot 1 ← q̃_k, slot j+1 ← slot j
        src = np.arange(n) if j == 0 else i_x + j * n + np.arange(n)
        m[i_x + (j + 1) * n + np.arange(n), src] = 1.0
    if rank and k_adapt is not None and xi is not None:
        # ∫ϑ over the period with y_k held: ϑ(t) = e^{−At}(x_c + B y_k), so (1 − a)/A (x_c + B y)
        theta_integral = ((1.0 - decay) / a_f)[:, None] * (x_rows + b_f[:, None] * y)
        m[i_w:] = -float(xi) * basis.T @ k_adapt @ (theta_integral - sigma * t_s * y)
        m[i_w + np.arange(rank), i_w + np.arange(rank)] += 1.0
    return m


@dataclass(frozen=True)
class LoopBound:
    """How far an arm's feedback gains are from the sampled loop's stability limit.

    Attributes:
        factor: g*, the factor on every K_ϑ,i, K_σ,i and Γ_k at which the loop loses
            stability (> 1: stable; the sizing keeps `GainSizing.stability_margin`).
        time: s, the trajectory instant whose posture sets g* (the fastest modes).
        participation: per joint, the feedback's share of the fastest mode there.
        adaptation_share: the adaptation stiffness Y_d Γ Y_dᵀ's share of it (0 without).
    """

    factor: float
    time: float
    participation: np.ndarray
    adaptation_share: float = 0.0


@remembered(LoopBound)
@one_blas_thread
def arm_stability_bound(gains, postures: ArmPostures, loop: SampledLoop, candidates: int = 3,
                        upper: float = 1e6, tolerance: float = 2e-3) -> LoopBound:
    """g* of validated OFT gains (per-joint arrays) along `postures`: the whole-arm loop
    (`arm_loop_matrix`, with the adaptation stiffness when `postures` has a regressor) is
    checked at the `candidates` postures whose fastest mode (`ArmPostures.fastest_mode`) is
    fastest, and g* is the smallest bisected factor among them (relative `tolerance`,
    stable side)."""
    kd, ks = np.asarray(gains.k_damping, float), np.asarray(gains.k_stiffness, float)
    sigma, a_f, b_f = float(gains.sigma), gains.filter_pole, gains.filter_gain
    weight = kd * np.asarray(b_f, float) + ks * sigma
    m_inv = postures.inverse_inertia
    k_adapt = postures.adaptation_stiffness(gains.adaptation_gain)
    stiff = np.zeros_like(m_inv) + np.diag(weight)
    if k_adapt is not None:
        stiff = stiff + k_adapt
    lam = np.max(np.linalg.eigvals(m_inv @ stiff).real, axis=1)
    order = np.argsort(lam)[::-1][:candidates]

    def stable(factor: float, k: int) -> bool:
        return spectral_radius(arm_loop_matrix(
            m_inv[k], factor * kd, factor * ks, sigma, a_f, b_f, loop,
            None if k_adapt is None else factor * k_adapt[k])) < 1.0

    best, where = upper, int(order[0])
    for k in order:
        g = _bisect_factor(functools.partial(stable, k=int(k)), upper, tolerance)
        if g < best:
            best, where = g, int(k)
    sub = ArmPostures(postures.times[where:where + 1], m_inv[where:where + 1],
                      None if postures.regressor is None
                      else postures.regressor[where:where + 1])
    _, _, joint, param = sub.fastest_mode(weight, gains.adaptation_gain
                                          if k_adapt is not None else None)
    return LoopBound(float(best), float(postures.times[where]), joint,
                     0.0 if param is None else float(param.sum()))


@remembered(LoopBound)
@one_blas_thread
def adaptation_bound(gains, postures: ArmPostures, loop: SampledLoop, candidates: int = 5,
                     upper: float = 1e6, tolerance: float = 2e-3) -> LoopBound:
    """g*_Γ of validated OFT gains along `postures` (with a regressor): the factor on every Γ_k
    alone (K_ϑ, K_σ as they are) at which the whole-arm loop with the whole adaptive law
    (`arm_loop_matrix` with K_Γ and ξ) loses stability, the smallest over the `candidates`
    postures whose fastest mode of M⁻¹(W + K_Γ) is fastest (docs/theory.md §8). `upper` when
    the law has no adaptation stiffness here (no regressor, or Γ of another length);
    `participation` holds the parameters' shares of the fastest mode at the worst posture."""
    k_adapt = postures.adaptation_stiffness(gains.adaptation_gain)
    if k_adapt is None:
        return LoopBound(float(upper), 0.0, np.zeros(0), 0.0)
    if not np.all(np.isfinite(k_adapt)):          # Γ so large that Y_d Γ Y_dᵀ overflows
        p = 0 if postures.regressor is None else postures.regressor.shape[2]
        return LoopBound(0.0, float(postures.times[0]), np.zeros(p), 1.0)
    kd, ks = np.asarray(gains.k_damping, float), np.asarray(gains.k_stiffness, float)
    sigma, a_f, b_f = float(gains.sigma), gains.filter_pole, gains.filter_gain
    weight = kd * np.asarray(b_f, float) + ks * sigma
    m_inv = postures.inverse_inertia
    lam = np.max(np.linalg.eigvals(m_inv @ (np.diag(weight) + k_adapt)).real, axis=1)
    order = np.argsort(lam)[::-1][:candidates]

    def stable(factor: float, k: int) -> bool:
        return spectral_radius(arm_loop_matrix(m_inv[k], kd, ks, sigma, a_f, b_f, loop,
                                               factor * k_adapt[k], float(gains.xi))) < 1.0

    best, where = upper, int(order[0])
    for k in order:
        g = _bisect_factor(functools.partial(stable, k=int(k)), upper, tolerance)
        if g < best:
            best, where = g, int(k)
    regressor = postures.regressor
    assert regressor is not None                  # k_adapt is None without one
    sub = ArmPostures(postures.times[where:where + 1], m_inv[where:where + 1],
                      regressor[where:where + 1])
    _, _, _, param = sub.fastest_mode(weight, gains.adaptation_gain)
    share = np.zeros(regressor.shape[2]) if param is None else param
    return LoopBound(float(best), float(postures.times[where]), share, float(share.sum()))


def _bisect_factor(stable, upper: float, tolerance: float) -> float:
    """The largest factor f (a lower bound within `tolerance`) with stable(f), scanning by 2
    from 1; `upper` if stable there, 0 if even 1e-6 is unstable."""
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
