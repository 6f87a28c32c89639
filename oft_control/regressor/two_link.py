"""The closed-form 5-parameter regressor of the two-link reference arm and its exact time
derivative (docs/theory.md §2).
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..model.robot import Robot
from .base import Regressor, _as_batch

GRAVITY = 9.81
"""Gravity acceleration of the two-link closed-form model, m/s² (Pinocchio's default)."""


class TwoLinkRegressor(Regressor):
    """Closed-form regressor of the two-link vertical arm (docs/theory.md §2), θ ∈ ℝ⁵.

    θ = (m2 lc2² + I2, m2 l1 lc2, m1 lc1² + m2 l1² + I1, m1 lc1 + m2 l1, m2 lc2).
    Args:
        link1_length: l1, m (kinematics are known; only the inertial parameters are unknown).
        gravity: g, m/s².
    """

    num_joints = 2
    parameter_names = ["m2*lc2^2+I2", "m2*l1*lc2", "m1*lc1^2+m2*l1^2+I1", "m1*lc1+m2*l1", "m2*lc2"]

    def __init__(self, link1_length: float = 1.0, gravity: float = GRAVITY) -> None:
        self.l1 = float(link1_length)
        self.g = float(gravity)

    def matrix(self, q, v, a) -> np.ndarray:
        single, (q, v, a) = _as_batch(q, v, a)
        c2, s2 = np.cos(q[:, 1]), np.sin(q[:, 1])
        c1, c12 = np.cos(q[:, 0]), np.cos(q[:, 0] + q[:, 1])
        v1, v2 = v[:, 0], v[:, 1]
        a1, a2 = a[:, 0], a[:, 1]
        g = self.g
        y = np.zeros((q.shape[0], 2, 5))
        y[:, 0, 0] = a1 + a2
        y[:, 0, 1] = c2 * (2 * a1 + a2) - s2 * (2 * v1 * v2 + v2 ** 2)
        y[:, 0, 2] = a1
        y[:, 0, 3] = g * c1
        y[:, 0, 4] = g * c12
        y[:, 1, 0] = a1 + a2
        y[:, 1, 1] = c2 * a1 + s2 * v1 ** 2
        y[:, 1, 4] = g * c12
        return y[0] if single else y

    def time_derivative(self, q, v, a, jerk) -> np.ndarray:
        single, (q, v, a, j) = _as_batch(q, v, a, jerk)
        c2, s2 = np.cos(q[:, 1]), np.sin(q[:, 1])
        s1, s12 = np.sin(q[:, 0]), np.sin(q[:, 0] + q[:, 1])
        v1, v2 = v[:, 0], v[:, 1]
        a1, a2 = a[:, 0], a[:, 1]
        j1, j2 = j[:, 0], j[:, 1]
        g = self.g
        yd = np.zeros((q.shape[0], 2, 5))
        yd[:, 0, 0] = j1 + j2
        yd[:, 0, 1] = (c2 * (2 * j1 + j2 - 2 * v1 * v2 ** 2 - v2 ** 3)
                       - s2 * (4 * a1 * v2 + 3 * a2 * v2 + 2 * v1 * a2))
        yd[:, 0, 2] = j1
        yd[:, 0, 3] = -g * s1 * v1
        yd[:, 0, 4] = -g * s12 * (v1 + v2)
        yd[:, 1, 0] = j1 + j2
        yd[:, 1, 1] = c2 * (j1 + v1 ** 2 * v2) + s2 * (2 * v1 * a1 - a1 * v2)
        yd[:, 1, 4] = -g * s12 * (v1 + v2)
        return yd[0] if single else yd

    def parameter_map(self) -> np.ndarray:
        """P (5 × 20) with θ = P π for the URDF's standard parameters π (a map of values)."""
        p = np.zeros((5, 20))
        m2, mc1x, mc2x, iyy1, iyy2 = 10, 1, 11, 6, 16   # indices into π (two bodies × 10)
        p[0, iyy2] = 1.0                                 # link 2 inertia about its joint axis
        p[1, mc2x] = self.l1                             # l1 · (m c)_2 along the link
        p[2, iyy1] = 1.0                                 # link 1 inertia about its joint axis
        p[2, m2] = self.l1 ** 2                          # + l1² m2
        p[3, mc1x] = 1.0                                 # (m c)_1 + l1 m2
        p[3, m2] = self.l1
        p[4, mc2x] = 1.0                                 # (m c)_2
        return p

    def true_parameters(self, robot: Robot) -> np.ndarray:
        if robot.nv != 2 or robot.num_bodies != 2:
            raise ConfigError(f"the closed-form two-link regressor needs a 2-joint arm; "
                              f"{robot.name} has {robot.nv} joints")
        return self.parameter_map() @ robot.standard_parameters()
