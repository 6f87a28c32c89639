"""Oracle controllers (docs/theory.md §6): they read the plant's *true* velocity, so they are an upper
bound for output feedback, not competitors. Both are typed `OracleController`: their
`evaluate` refuses to run without the velocity.

* `ComputedTorqueOracle`: τ = Y(q, q̇, q̈_cmd) θ_model = M̂(q) q̈_cmd + Ĉ(q, q̇) q̇ + ĝ(q) with
  q̈_cmd = q̈_d + 2ζω (q̇_d − q̇) + ω² (q_d − q). With the exact model the error obeys
  ë + 2ζω ė + ω² e = 0. Stateless.
* `SlotineLiOracle`: s = ė + Λe, q̇_r = q̇_d + Λe, q̈_r = q̈_d + Λė,
  τ = Y_SL θ̂ + K_D s, θ̂̇ = Γ Y_SLᵀ s with Y_SL θ = M(q) q̈_r + C(q, q̇) q̇_r + g(q).
  State z = θ̂.

The Slotine–Li regressor comes from three calls of any `Regressor` (the two-link closed form
or Pinocchio's base-parameter one): Y(q, 0, q̈_r) + ¼[Y(q, q̇+q̇_r, 0) − Y(q, q̇−q̇_r, 0)].
Y(q, v, 0) θ = C(q, v) v + g(q) is quadratic in v; the polarization identity turns it into
the symmetric bilinear form, which for a Christoffel C equals C(q, q̇) q̇_r. (Y(q, q̇_r, q̈_r)
would give C(q, q̇_r) q̇_r: a common mistake.)

Discretisation: in sampled-data mode the simulator must hand `evaluate_with_velocity` the
velocity sampled with q at each instant; θ̂ is integrated over the period with both held.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..regressor.base import Regressor
from ..trajectory import MultiSineTrajectory
from .base import OracleController, matvec, tmatvec
from .baseline_gains import ComputedTorqueGains, SlotineLiGains


def slotine_li_regressor(regressor: Regressor, q, v, v_ref, a_ref) -> np.ndarray:
    """Y_SL(q, q̇, q̇_r, q̈_r) with Y_SL θ = M(q) q̈_r + C(q, q̇) q̇_r + g(q); (…, n, p)."""
    q, v, v_ref, a_ref = (np.asarray(x, dtype=float) for x in (q, v, v_ref, a_ref))
    zero = np.zeros_like(q)
    return (regressor.matrix(q, zero, a_ref)
            + 0.25 * (regressor.matrix(q, v + v_ref, zero) - regressor.matrix(q, v - v_ref, zero)))


def _check_sizes(regressor: Regressor, trajectory: MultiSineTrajectory, name: str, theta) -> np.ndarray:
    if trajectory.num_joints != regressor.num_joints:
        raise ConfigError(f"trajectory {trajectory.name!r} has {trajectory.num_joints} joints; "
                          f"the regressor {regressor.num_joints}")
    theta = np.asarray(theta, dtype=float)
    if theta.shape != (regressor.num_parameters,):
        raise ConfigError(f"{name} has shape {theta.shape}; the regressor has "
                          f"{regressor.num_parameters} parameters")
    return theta


class ComputedTorqueOracle(OracleController):
    """Computed torque with the true velocity and a fixed model θ_model.

    Args:
        regressor: Y(q, v, a) (evaluated at the measured q and the true v).
        trajectory: the desired trajectory q_d(t).
        gains: `ComputedTorqueGains` (ω in rad/s, ζ, per joint).
        theta_model (array_like): the model parameters (exact, or deliberately wrong).
    """

    name = "computed_torque_oracle"
    gains_class = ComputedTorqueGains

    def __init__(self, regressor: Regressor, trajectory: MultiSineTrajectory,
                 gains: ComputedTorqueGains, theta_model) -> None:
        self.theta_model = _check_sizes(regressor, trajectory, "theta_model", theta_model)
        self.regressor = regressor
        self.trajectory = trajectory
        self.gains = gains.validated(regressor.num_joints, None)

    @property
    def state_size(self) -> int:
        return 0

    def initial_state(self, ref0, q_meas0):
        return np.zeros(np.shape(q_meas0)[:-1] + (0,))

    def evaluate_with_velocity(self, ref, q_meas, v, z):
        w, zeta = self.gains.natural_frequency, self.gains.damping_ratio
        a_cmd = ref.qdd + 2 * zeta * w * (ref.qd - v) + w * w * (ref.q - q_meas)
        tau = matvec(self.regressor.matrix(q_meas, v, a_cmd), self.theta_model)
        return tau, np.zeros(np.shape(z))

    def config(self) -> dict:
        return {"name": self.name, "gains": self.gains.to_dict(),
                "theta_model": self.theta_model.tolist(),
                "regressor": type(self.regressor).__name__}


class SlotineLiOracle(OracleController):
    """Slotine–Li adaptive control with the true velocity.

    Args:
        regressor: Y(q, v, a) for the three-call Slotine–Li regressor.
        trajectory: the desired trajectory q_d(t).
        gains: `SlotineLiGains` (Λ in 1/s, K_D in N·m·s/rad per joint, Γ per parameter).
        theta_initial (array_like): θ̂(0).
    """

    name = "slotine_li_oracle"
    gains_class = SlotineLiGains

    def __init__(self, regressor: Regressor, trajectory: MultiSineTrajectory,
                 gains: SlotineLiGains, theta_initial) -> None:
        self.theta_initial = _check_sizes(regressor, trajectory, "theta_initial", theta_initial)
        self.regressor = regressor
        self.trajectory = trajectory
        self.gains = gains.validated(regressor.num_joints, regressor.num_parameters)

    @property
    def state_size(self) -> int:
        return self.regressor.num_parameters

    def initial_state(self, ref0, q_meas0):
        return np.broadcast_to(self.theta_initial,
                               np.shape(q_meas0)[:-1] + self.theta_initial.shape).copy()

    def evaluate_with_velocity(self, ref, q_meas, v, z):
        lam = self.gains.error_slope
        e, e_dot = ref.q - q_meas, ref.qd - v
        s = e_dot + lam * e
        y = slotine_li_regressor(self.regressor, q_meas, v, ref.qd + lam * e, ref.qdd + lam * e_dot)
        tau = matvec(y, z) + self.gains.damping * s
        return tau, self.gains.adaptation_gain * tmatvec(y, s)

    def parameter_estimate(self, ref, q_meas, z):
        return np.array(z, copy=True)

    def config(self) -> dict:
        return {"name": self.name, "gains": self.gains.to_dict(),
                "theta_initial": self.theta_initial.tolist(),
                "regressor": type(self.regressor).__name__}
