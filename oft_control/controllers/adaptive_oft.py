"""The adaptive output-feedback tracking controller (Moreno-Valenzuela & González, CDC 2006).

    ϑ = x_c + B q̃,             ẋ_c = −A tanh(ϑ),                  x_c(0) = −B q̃(0)
    θ̂ = Γ (Y_dᵀ q̃ + z),        ż = −Ẏ_dᵀ q̃ − ξ Y_dᵀ (tanh(ϑ) − tanh(σ q̃))
    τ = Y_d θ̂ + K_ϑ tanh(ϑ) + K_σ tanh(σ q̃)                        (applied as sat(τ))

with q̃ = q_d − q_meas. Controller state (x_c, z) ∈ ℝⁿ⁺ᵖ; no velocity is used.
In continuous-time simulation the state is integrated with the plant (RK4, evaluated at every
stage). In sampled-data mode (`SensorModel(sample_rate_hz=f_s)`) τ is computed at each sample
instant t_j from the held reading y_j and held (ZOH) for T_s = 1/f_s, while (x_c, z) is
integrated over [t_j, t_j + T_s) by the same RK4 substeps (T_s/m each) with q_meas = y_j and,
by default (`SimulationOptions.hold_reference`), q_d, Y_d, Ẏ_d of t_j held: the flow of the
controller ODE under zero-order-held inputs (a ZOH discretisation, up to RK4 error), not
forward Euler or Tustin. Holding only y_j while q_d keeps moving (hold_reference=False) feeds
the filter a sawtooth q̃ and biases ϑ by ≈ −B q̇ T_s/2; at 1 kHz on the two-link arm that
raises the final error from 4.8e-4 to 2.1e-3 rad.
"""

from __future__ import annotations

import copy
from typing import ClassVar

import numpy as np

from ..errors import ConfigError
from ..regressor.base import Regressor
from ..trajectory import MultiSineTrajectory
from .base import AdaptiveRegressorController, Controller, ReferenceSample, matvec, tmatvec
from .gains import GainSet, OFTGains


class OFTFeedback:
    """The shared filter + saturated feedback: K_ϑ tanh(ϑ) + K_σ tanh(σ q̃), ẋ_c = −A tanh(ϑ)."""

    def __init__(self, gains: OFTGains, num_joints: int, num_parameters: int | None) -> None:
        self.gains = gains.validated(num_joints, num_parameters)

    def terms(self, q_err: np.ndarray, x_c: np.ndarray):
        """(tanh ϑ, tanh σq̃, feedback torque N·m, ẋ_c) for tracking error q̃ and filter state."""
        g = self.gains
        t_filter = np.tanh(x_c + g.filter_gain * q_err)
        t_error = np.tanh(g.sigma * q_err)
        return (t_filter, t_error, g.k_damping * t_filter + g.k_stiffness * t_error,
                -g.filter_pole * t_filter)


class _OFTLaw:
    """What the two OFT laws share beyond `OFTFeedback`: their gains class and fastest mode."""

    gains_class: ClassVar[type[GainSet] | None] = OFTGains     # Controller's declaration
    gains: OFTGains

    def fastest_rate(self) -> float:
        """max A (1/s): the velocity filter's pole."""
        return float(np.max(self.gains.filter_pole))


class AdaptiveOFT(_OFTLaw, AdaptiveRegressorController):
    """Adaptive OFT with a saturated velocity filter and a velocity-free update law.

    Args:
        regressor: Y and Ẏ (closed-form two-link or Pinocchio base parameters).
        trajectory: the desired trajectory q_d(t).
        gains: `OFTGains` (Γ has one entry per regressor parameter).
        theta_initial (array_like): θ̂(0), the user's initial estimate (always explicit).
    """

    name = "adaptive_oft"

    def __init__(self, regressor: Regressor, trajectory: MultiSineTrajectory, gains: OFTGains,
                 theta_initial) -> None:
        self._init_adaptive(regressor, trajectory, theta_initial)
        self.feedback = OFTFeedback(gains, regressor.num_joints, regressor.num_parameters)
        self.gains = self.feedback.gains

    def initial_state(self, ref0, q_meas0):
        q_err = ref0.q - np.asarray(q_meas0, float)
        x_c = -self.gains.filter_gain * q_err
        z = self.theta_initial / self.gains.adaptation_gain - tmatvec(ref0.regressor, q_err)
        return np.concatenate([x_c, z], axis=-1)

    def evaluate(self, ref, q_meas, z):
        n = self.num_joints
        q_err = ref.q - q_meas
        t_filter, t_error, tau_fb, x_c_dot = self.feedback.terms(q_err, z[..., :n])
        theta_hat = self.gains.adaptation_gain * (tmatvec(ref.regressor, q_err) + z[..., n:])
        tau = matvec(ref.regressor, theta_hat) + tau_fb
        z_dot = (-tmatvec(ref.regressor_rate, q_err)
                 - self.gains.xi * tmatvec(ref.regressor, t_filter - t_error))
        return tau, np.concatenate([x_c_dot, z_dot], axis=-1)

    def parameter_estimate(self, ref, q_meas, z):
        q_err = ref.q - q_meas
        return self.gains.adaptation_gain * (tmatvec(ref.regressor, q_err) + z[..., self.num_joints:])

    def filter_output(self, ref, q_meas, z):
        return z[..., :self.num_joints] + self.gains.filter_gain * (ref.q - q_meas)

    def config(self) -> dict:
        return {"name": self.name, "gains": self.gains.to_dict(),
                "theta_initial": self.theta_initial.tolist(),
                "regressor": type(self.regressor).__name__}

    def kernel_parameters(self) -> dict | None:
        """The compiled loop implements exactly this `evaluate` (a subclass that changes the
        law gets None, i.e. the numpy loop, unless it provides its own)."""
        if type(self).evaluate is not AdaptiveOFT.evaluate:
            return None
        return {"vector": _kernel_vector(self.gains, self.gains.adaptation_gain,
                                         np.zeros(self.regressor.num_parameters)),
                "adaptive": True}

    @classmethod
    def stack(cls, controllers):
        """The members as one controller: gains and θ̂(0) with a leading batch axis."""
        c0 = controllers[0]
        if all(c is c0 for c in controllers):
            return c0
        s = _stacked_copy(controllers, with_gamma=True)
        s.theta_initial = np.stack([c.theta_initial for c in controllers])
        return s


def _kernel_vector(gains: OFTGains, gamma, theta_model) -> np.ndarray:
    """[K_ϑ, K_σ, σ, A, B, Γ, ξ, θ_model] in the compiled loop's layout."""
    return np.concatenate([gains.k_damping, gains.k_stiffness, [gains.sigma], gains.filter_pole,
                           gains.filter_gain, np.asarray(gamma, float), [gains.xi],
                           np.asarray(theta_model, float)]).astype(float)


def _stacked_copy(controllers, with_gamma: bool):
    """A shallow copy of controllers[0] whose gains carry a leading batch axis (B, ·)."""
    gains = [c.gains for c in controllers]

    def rows(name):
        return np.stack([np.asarray(getattr(g, name), float) for g in gains])

    stacked = OFTGains(
        k_damping=rows("k_damping"), k_stiffness=rows("k_stiffness"),
        sigma=np.array([g.sigma for g in gains])[:, None], filter_pole=rows("filter_pole"),
        filter_gain=rows("filter_gain"),
        adaptation_gain=rows("adaptation_gain") if with_gamma else np.zeros((len(gains), 0)),
        xi=np.array([g.xi for g in gains])[:, None])
    s = copy.copy(controllers[0])
    s.feedback = copy.copy(controllers[0].feedback)
    s.gains = s.feedback.gains = stacked
    return s


class FixedModelOFT(_OFTLaw, Controller):
    """Non-adaptive OFT: the same filter and feedback, feedforward τ_d = Y_d θ_model (fixed).

    `theta_model` may be exact or deliberately wrong; it shows what adaptation buys.
    Sampled data: the filter state x_c is integrated like `AdaptiveOFT`'s (held reading over
    each sample period, RK4 substeps), τ is held between samples.
    """

    name = "oft_fixed_model"

    def __init__(self, regressor: Regressor, trajectory: MultiSineTrajectory, gains: OFTGains,
                 theta_model) -> None:
        self.regressor = regressor
        self.trajectory = trajectory
        self.feedback = OFTFeedback(gains, regressor.num_joints, None)
        self.gains = self.feedback.gains
        self.theta_model = np.asarray(theta_model, dtype=float)
        if self.theta_model.shape != (regressor.num_parameters,):
            raise ConfigError(f"theta_model has shape {self.theta_model.shape}; the regressor "
                              f"has {regressor.num_parameters} parameters")

    @property
    def state_size(self) -> int:
        return self.num_joints

    def reference(self, t) -> ReferenceSample:
        r = super().reference(t)
        tau_d = matvec(self.regressor.matrix(r.q, r.qd, r.qdd), self.theta_model)
        return ReferenceSample(r.t, r.q, r.qd, r.qdd, r.qddd, torque=tau_d)

    def initial_state(self, ref0, q_meas0):
        return -self.gains.filter_gain * (ref0.q - np.asarray(q_meas0, float))

    def evaluate(self, ref, q_meas, z):
        _, _, tau_fb, x_c_dot = self.feedback.terms(ref.q - q_meas, z)
        return ref.torque + tau_fb, x_c_dot

    def filter_output(self, ref, q_meas, z):
        return z + self.gains.filter_gain * (ref.q - q_meas)

    def config(self) -> dict:
        return {"name": self.name, "gains": self.gains.to_dict(),
                "theta_model": self.theta_model.tolist(),
                "regressor": type(self.regressor).__name__}

    def kernel_parameters(self) -> dict | None:
        """The compiled loop implements exactly this `evaluate` (see `AdaptiveOFT`)."""
        if type(self).evaluate is not FixedModelOFT.evaluate:
            return None
        return {"vector": _kernel_vector(self.gains, np.zeros(self.regressor.num_parameters),
                                         self.theta_model), "adaptive": False}

    @classmethod
    def stack(cls, controllers):
        """The members as one controller: gains and τ_d = Y_d θ_model per member."""
        c0 = controllers[0]
        if all(c is c0 for c in controllers):
            return c0
        s = _stacked_copy(controllers, with_gamma=False)
        theta = np.stack([c.theta_model for c in controllers])          # (B, p)
        base_reference = Controller.reference.__get__(s)

        def reference(t, _theta=theta, _reg=c0.regressor):
            r = base_reference(t)
            y = _reg.matrix(r.q, r.qd, r.qdd)                          # (T, n, p)
            tau_d = (y[:, None] @ _theta[None, :, :, None])[..., 0]    # (T, B, n)
            return ReferenceSample(r.t, r.q, r.qd, r.qdd, r.qddd, torque=tau_d)
        s.theta_model = theta
        s.reference = reference
        return s
