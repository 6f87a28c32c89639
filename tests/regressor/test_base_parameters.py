"""Base parameters by pivoted QR, Y_base·θ_base = Y·θ = RNEA, and Ẏ_d for a general arm."""

from __future__ import annotations

import numpy as np
import pytest

from oft_control import load_robot
from oft_control.regressor.base_parameters import BaseParameterRegressor, random_states
from oft_control.regressor.two_link import TwoLinkRegressor
from oft_control.trajectory import home_trajectory, paper_trajectory


def _states(robot, count=10, seed=3):
    return list(random_states(robot, count, np.random.default_rng(seed)))


def test_two_link_six_base_parameters_and_relation_to_closed_form():
    """Numeric base set: 6 parameters (the in-plane perpendicular centre-of-mass offsets
    m·c_z of both links are identifiable, though zero in the URDF). The closed-form model has
    5 and is another parametrisation: on this URDF Y_base θ_base = Y_5 θ_5 = RNEA, and the two
    regressors stacked span 7 dimensions (docs/theory.md §2)."""
    robot = load_robot("two_link")
    base, closed = BaseParameterRegressor(robot), TwoLinkRegressor()
    assert base.num_parameters == 6
    assert {"joint1.mcz", "joint2.mcz"} <= set(base.parameter_names)
    theta_b, theta_5 = base.true_parameters(robot), closed.true_parameters(robot)
    np.testing.assert_allclose(theta_5, [5 / 3, 2.5, 25 / 3, 10, 2.5], rtol=1e-2)  # docs/theory.md §1
    stacked = []
    for q, v, a in _states(robot, 40):
        tau = robot.inverse_dynamics(q, v, a)
        y_b, y_5 = base.matrix(q, v, a), closed.matrix(q, v, a)
        np.testing.assert_allclose(y_b @ theta_b, tau, rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(y_5 @ theta_5, tau, rtol=1e-10, atol=1e-10)
        stacked.append(np.hstack([y_b, y_5]))
    assert np.linalg.matrix_rank(np.vstack(stacked), tol=1e-8) == 7


def test_two_link_ydot_matches_closed_form():
    """Ẏ_base (exact in q⃛ and q̇, central difference in q) against the analytic two-link Ẏ_d:
    on every parameter direction with the perpendicular offsets m·c_z = 0 (where the two
    models agree), Ẏ_base K e = Ẏ_5 P e to ≤ 1e-6 relative."""
    robot = load_robot("two_link")
    base, closed = BaseParameterRegressor(robot), TwoLinkRegressor()
    k, p = base.base_map(), closed.parameter_map()
    keep = [i for i in range(20) if i % 10 != 3]               # drop mcz of both bodies
    s = paper_trajectory("T3").evaluate(np.linspace(0.3, 7.0, 25))
    for q, v, a, j in zip(s.q, s.qd, s.qdd, s.qddd):
        np.testing.assert_allclose(base.matrix(q, v, a) @ k[:, keep],
                                   closed.matrix(q, v, a) @ p[:, keep], atol=1e-12)
        expected = closed.time_derivative(q, v, a, j) @ p[:, keep]
        got = base.time_derivative(q, v, a, j) @ k[:, keep]
        assert np.abs(got - expected).max() <= 1e-6 * np.abs(expected).max()


@pytest.mark.parametrize("name, count", [("ur5", 36), ("panda", 43)])
def test_counts_identity_and_ydot(name, count):
    robot = load_robot(name)
    reg = BaseParameterRegressor(robot)
    assert reg.num_parameters == count
    assert reg.rank_gap[0] > 1e-3 > 1e-12 > reg.rank_gap[1]          # a clear numerical rank
    theta = reg.true_parameters(robot)
    for q, v, a in _states(robot):
        tau = robot.inverse_dynamics(q, v, a)
        assert np.abs(reg.matrix(q, v, a) @ theta - tau).max() <= 1e-10 * np.abs(tau).max()
    lower, upper = robot.position_limits
    traj = home_trajectory(robot.home_posture(), lower, upper)
    h = 1e-4
    for t in (0.7, 2.3, 4.1):
        s, sp, sm = traj.evaluate(t), traj.evaluate(t + h), traj.evaluate(t - h)
        numeric = (reg.matrix(sp.q, sp.qd, sp.qdd) - reg.matrix(sm.q, sm.qd, sm.qdd)) / (2 * h)
        analytic = reg.time_derivative(s.q, s.qd, s.qdd, s.qddd)
        assert np.abs(analytic - numeric).max() <= 1e-6 * np.abs(numeric).max()


def test_armature_columns():
    """RNEA adds armature·q̈; with non-zero armature the regressor gets diag(q̈) columns."""
    robot = load_robot("two_link")
    robot.model.armature = np.array([0.3, 0.05])
    robot = robot.copy()
    reg = BaseParameterRegressor(robot)
    assert reg.include_armature and reg.num_parameters == 7   # joint-2 armature is separate
    theta = reg.true_parameters(robot)
    for q, v, a in _states(robot):
        np.testing.assert_allclose(reg.matrix(q, v, a) @ theta, robot.inverse_dynamics(q, v, a),
                                   rtol=1e-10, atol=1e-10)
    plain = BaseParameterRegressor(robot, include_armature=False)
    q, v, a = _states(robot, 1)[0]
    assert np.abs(plain.matrix(q, v, a) @ plain.true_parameters(robot)
                  - robot.inverse_dynamics(q, v, a)).max() > 1e-3


def test_a_one_joint_arm_has_a_two_dimensional_regressor():
    """Two-link with joint2 locked at 0.1 rad is a one-joint arm: Pinocchio returns its regressor
    row as a vector; Y_base (1 × p) · θ_base = RNEA (≤ 1e-10 N·m) at 10 random states, and a
    batch of states gives (10, 1, p)."""
    robot = load_robot("two_link", lock_joints={"joint2": 0.1})
    assert robot.nv == 1
    reg = BaseParameterRegressor(robot)
    theta = reg.true_parameters(robot)
    q, v, a = (np.array(x) for x in zip(*_states(robot)))
    y = reg.matrix(q, v, a)
    assert y.shape == (10, 1, reg.num_parameters)
    for k in range(10):
        np.testing.assert_allclose(y[k] @ theta, robot.inverse_dynamics(q[k], v[k], a[k]),
                                   atol=1e-10)
