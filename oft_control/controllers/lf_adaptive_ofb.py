"""Linear-filter adaptive output-feedback tracking (Dawson-group style, semi-global; docs/theory.md §6).

    ṗ = −(k+1) p + (k²+1) q̃,      e_f = −k q̃ + p,                   p(0) = k q̃(0)  (e_f(0) = 0)
    θ̂ = Γ (z + Y_dᵀ q̃),          ż = Y_dᵀ (q̃ + e_f) − Ẏ_dᵀ q̃,       z(0) = Γ⁻¹θ̂(0) − Y_d(0)ᵀq̃(0)
    τ = Y_d θ̂ − k e_f + q̃

with q̃ = q_d − q_meas and k diagonal (one value per joint). The update law is the velocity-free
form of θ̂̇ = Γ Y_dᵀ (dq̃/dt + q̃ + e_f), and ė_f = −e_f − k(dq̃/dt + q̃ + e_f) + q̃. The law has
no torque bound by design: the loop's stiffness rises from (k²+1)/(k+1) at low frequency to
k²+1 N·m/rad at high frequency. Controller state (p, z) ∈ ℝⁿ⁺ᵖ; no velocity is used.

Discretisation: a continuous-time state, integrated with the plant (RK4) in continuous time;
in sampled-data mode it is integrated over each sample period with the measurement held.
"""

from __future__ import annotations

import numpy as np

from ..regressor.base import Regressor
from ..trajectory import MultiSineTrajectory
from .base import AdaptiveRegressorController, matvec, tmatvec
from .baseline_gains import LinearFilterGains


class LinearFilterAdaptiveOFB(AdaptiveRegressorController):
    """Adaptive output feedback with a linear velocity filter (unbounded torque by design).

    Args:
        regressor: Y and Ẏ along the desired trajectory.
        trajectory: the desired trajectory q_d(t).
        gains: `LinearFilterGains` (k per joint, Γ per parameter).
        theta_initial (array_like): θ̂(0), the initial estimate (always explicit).
    """

    name = "lf_adaptive_ofb"
    gains_class = LinearFilterGains

    def __init__(self, regressor: Regressor, trajectory: MultiSineTrajectory,
                 gains: LinearFilterGains, theta_initial) -> None:
        self._init_adaptive(regressor, trajectory, theta_initial)
        self.gains = gains.validated(regressor.num_joints, regressor.num_parameters)

    def initial_state(self, ref0, q_meas0):
        q_err = ref0.q - np.asarray(q_meas0, float)
        p = self.gains.feedback_gain * q_err
        z = self.theta_initial / self.gains.adaptation_gain - tmatvec(ref0.regressor, q_err)
        return np.concatenate([p, z], axis=-1)

    def evaluate(self, ref, q_meas, z):
        n, k = self.num_joints, self.gains.feedback_gain
        q_err = ref.q - q_meas
        p = z[..., :n]
        e_f = -k * q_err + p
        theta_hat = self.gains.adaptation_gain * (z[..., n:] + tmatvec(ref.regressor, q_err))
        tau = matvec(ref.regressor, theta_hat) - k * e_f + q_err
        p_dot = -(k + 1) * p + (k * k + 1) * q_err
        z_dot = tmatvec(ref.regressor, q_err + e_f) - tmatvec(ref.regressor_rate, q_err)
        return tau, np.concatenate([p_dot, z_dot], axis=-1)

    def parameter_estimate(self, ref, q_meas, z):
        q_err = ref.q - q_meas
        return self.gains.adaptation_gain * (z[..., self.num_joints:]
                                             + tmatvec(ref.regressor, q_err))

    def filter_output(self, ref, q_meas, z):
        """e_f = −k q̃ + p (a filtered, sign-reversed velocity error)."""
        return -self.gains.feedback_gain * (ref.q - q_meas) + z[..., :self.num_joints]

    def fastest_rate(self) -> float:
        """max (k + 1) (1/s): the linear filter's pole."""
        return float(np.max(self.gains.feedback_gain) + 1.0)

    def config(self) -> dict:
        return {"name": self.name, "gains": self.gains.to_dict(),
                "theta_initial": self.theta_initial.tolist(),
                "regressor": type(self.regressor).__name__}
