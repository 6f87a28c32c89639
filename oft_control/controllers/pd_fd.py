"""PD control with a finite-difference velocity estimate (docs/theory.md §6), with or without a
desired-gravity feedforward.

Sampled law (period T_s, zero-order hold of τ), state z = p ∈ ℝⁿ (rad) = the previous sample:

    v̂_k = (q_k − p_k)/T_s,    τ_k = K_p (q_d,k − q_k) + K_d (q̇_d,k − v̂_k) [+ ĝ(q_d,k)],
    p ← q_k after τ_k (`post_sample`),   p_0 = q_0  (so v̂_0 = 0).

ĝ(q_d) = Y(q_d, 0, 0) θ_model is the gravity of the controller's fixed model. With encoder
quantization every count step of q_k becomes a torque spike K_d·(2π/counts)/T_s.

Discretisation: the state is a discrete memory (`DiscreteStateController`): the sampled-data
simulator calls `post_sample` at each sample instant after τ_k, which stores p = q_k; the ż
returned by `evaluate`, ṗ = (q_meas − p)/T_s, is then exactly 0 over the period (the reading
is held), so p stays q_k until the next instant. In continuous time the same ż is integrated:
v̂ = (q − p)/T_s is then the dirty derivative s/(1 + T_s s) applied to q, the continuous-time
limit of the finite difference (a first-order lag of time constant T_s).
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..regressor.base import Regressor
from ..trajectory import MultiSineTrajectory
from .base import ReferenceSample, matvec
from .baseline_gains import PDGains
from .sampled import DiscreteStateController


class PDFiniteDifference(DiscreteStateController):
    """PD with finite-difference velocity, τ = K_p q̃ + K_d (q̇_d − v̂).

    Args:
        trajectory: the desired trajectory q_d(t).
        gains: `PDGains` (stiffness K_p in N·m/rad, damping K_d in N·m·s/rad, per joint).
        sample_period: T_s of the finite difference, s (1/f_s of the sampled controller).
    """

    name = "pd_fd"
    gains_class = PDGains

    @classmethod
    def from_setup(cls, setup, gains):
        """T_s = the setup's sample period."""
        return cls(setup.trajectory, gains, setup.sample_period)

    def __init__(self, trajectory: MultiSineTrajectory, gains: PDGains,
                 sample_period: float) -> None:
        self.trajectory = trajectory
        self.gains = gains.validated(trajectory.num_joints, None)
        if not (np.isfinite(sample_period) and sample_period > 0):
            raise ConfigError(f"sample_period = {sample_period!r} s must be a finite number > 0")
        self.sample_period = float(sample_period)

    @property
    def state_size(self) -> int:
        return self.num_joints

    def initial_state(self, ref0, q_meas0):
        return np.array(q_meas0, dtype=float, copy=True)

    def _feedforward(self, ref: ReferenceSample):
        return 0.0

    def evaluate(self, ref, q_meas, z):
        v_hat = (q_meas - z) / self.sample_period
        tau = (self.gains.stiffness * (ref.q - q_meas) + self.gains.damping * (ref.qd - v_hat)
               + self._feedforward(ref))
        return tau, v_hat

    def post_sample(self, ref, q_meas, z):
        return np.array(q_meas, dtype=float, copy=True)

    def fastest_rate(self) -> float:
        """1/T_s (1/s): the pole of the continuous-time dirty derivative."""
        return 1.0 / self.sample_period

    def velocity_estimate(self, q_meas, z) -> np.ndarray:
        """v̂ = (q − p)/T_s, rad/s."""
        return (q_meas - z) / self.sample_period

    def config(self) -> dict:
        return {"name": self.name, "gains": self.gains.to_dict(),
                "sample_period_s": self.sample_period}


class PDFiniteDifferenceGravity(PDFiniteDifference):
    """`PDFiniteDifference` plus the desired-gravity feedforward ĝ(q_d) = Y(q_d, 0, 0) θ_model.

    Args:
        regressor: Y (only Y(q, 0, 0) is used: the gravity part).
        trajectory: as for `PDFiniteDifference`.
        gains: as for `PDFiniteDifference`.
        sample_period: as for `PDFiniteDifference`.
        theta_model (array_like): the controller's fixed model parameters (exact or deliberately wrong).
    """

    name = "pd_fd_gravity"

    @classmethod
    def from_setup(cls, setup, gains):
        """Gravity of the setup's model parameters; T_s = its sample period."""
        return cls(setup.regressor, setup.trajectory, gains, setup.sample_period,
                   setup.theta_model)

    def __init__(self, regressor: Regressor, trajectory: MultiSineTrajectory, gains: PDGains,
                 sample_period: float, theta_model) -> None:
        super().__init__(trajectory, gains, sample_period)
        if trajectory.num_joints != regressor.num_joints:
            raise ConfigError(f"trajectory {trajectory.name!r} has {trajectory.num_joints} joints; "
                              f"the regressor {regressor.num_joints}")
        self.regressor = regressor
        self.theta_model = np.asarray(theta_model, dtype=float)
        if self.theta_model.shape != (regressor.num_parameters,):
            raise ConfigError(f"theta_model has shape {self.theta_model.shape}; the regressor "
                              f"has {regressor.num_parameters} parameters")

    def reference(self, t) -> ReferenceSample:
        r = super().reference(t)
        zero = np.zeros_like(r.q)
        gravity = matvec(self.regressor.matrix(r.q, zero, zero), self.theta_model)
        return ReferenceSample(r.t, r.q, r.qd, r.qdd, r.qddd, torque=gravity)

    def _feedforward(self, ref):
        return ref.torque

    def config(self) -> dict:
        return {**super().config(), "theta_model": self.theta_model.tolist(),
                "regressor": type(self.regressor).__name__}
