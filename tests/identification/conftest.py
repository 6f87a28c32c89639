"""Logs with a known truth for the identification tests, made without a closed loop: the arm
is taken to follow a Fourier trajectory exactly, and τ is its inverse dynamics (RNEA with the
plant's armature) plus the friction law, so every logged row satisfies the model."""

from __future__ import annotations

import numpy as np
import pytest

from oft_control.identification.fourier import FourierTrajectory
from oft_control.identification.log import TorqueLog
from oft_control.model.catalog import load_robot
from oft_control.model.friction import JointFriction

FRICTION = JointFriction("viscous+coulomb", viscous=(2.0, 0.3), coulomb=(3.0, 1.0),
                         smoothing=0.01)
ARMATURE = np.array([0.0, 0.2])


def two_link_trajectory() -> FourierTrajectory:
    return FourierTrajectory.at_rest("test", [0.6, 0.3], 2 * np.pi / 4.0,
                                     [[0.5, -0.4], [0.8, 0.3]], [[0.3, 0.2], [-0.4, 0.25]])


def synthetic_log(robot, trajectory, duration: float = 8.0, rate: float = 500.0,
                  friction: JointFriction | None = FRICTION, armature=ARMATURE,
                  position_noise: float = 0.0, counts: int | None = None,
                  torque_noise: float = 0.0, seed: int = 0) -> TorqueLog:
    """A log of `robot` (with `armature`, kg·m²) following `trajectory` exactly."""
    rng = np.random.default_rng(seed)
    plant = robot.copy()
    plant.model.armature[:] = armature
    t = np.arange(int(duration * rate)) / rate
    s = trajectory.evaluate(t)
    tau = np.array([plant.inverse_dynamics(q, v, a) for q, v, a in zip(s.q, s.qd, s.qdd)])
    if friction is not None:
        tau = tau + friction.torque(s.qd)
    q = s.q + position_noise * rng.standard_normal(s.q.shape)
    if counts:
        q = np.round(q / (2 * np.pi / counts)) * (2 * np.pi / counts)
    tau = tau + torque_noise * rng.standard_normal(tau.shape)
    return TorqueLog(t, q, tau, tuple(robot.joint_names), source="synthetic")


@pytest.fixture(scope="session")
def two_link():
    return load_robot("two_link", effort_limit=(400.0, 80.0))
