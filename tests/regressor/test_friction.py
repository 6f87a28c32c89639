"""FrictionAwareRegressor: Y θ_aug against RNEA + friction, Ẏ against central differences in
time, fast and slow reference paths, and the Γ_f sizing rule (docs/theory.md §7)."""

import numpy as np
import pytest

from oft_control.controllers import AdaptiveOFT, two_link_preset
from oft_control.errors import ConfigError
from oft_control.controllers.feasibility import required_torque
from oft_control.model.friction import CICESE_TWO_LINK_FRICTION, PANDA_SIGMOID_FRICTION, JointFriction
from oft_control.controllers.sizing import FrictionGainSizing, friction_adaptation_gains
from oft_control.regressor.friction import FrictionAwareRegressor, friction_column_peaks
from oft_control.regressor.base_parameters import BaseParameterRegressor, random_states
from oft_control.regressor.base import Regressor
from oft_control.model.catalog import load_robot
from oft_control.trajectory import home_trajectory, paper_trajectory

EPS = 0.01


@pytest.fixture(scope="module")
def ur5():
    """UR5 with rotor inertias set on the plant (the URDF has none)."""
    robot = load_robot("ur5").copy()
    robot.model.armature = np.array([0.4, 0.4, 0.3, 0.1, 0.1, 0.05])
    robot.data = robot.model.createData()
    return robot


@pytest.fixture(scope="module")
def ur5_base(ur5):
    """Base-parameter regressor of the UR5 without armature columns."""
    return BaseParameterRegressor(ur5, include_armature=False)


def _plant_torque(robot, friction, q, v, a):
    """RNEA (with the model's armature · a) + f_v q̇ + f_c tanh(q̇/ε), N·m."""
    return robot.inverse_dynamics(q, v, a) + friction.torque(v)


def test_two_link_identity_with_friction_and_rotor_inertia(two_link, closed_form, rng):
    """Y θ_aug = RNEA + f_v q̇ + f_c tanh(q̇/ε) + J_m q̈ (≤ 1e-9 N·m) at 100 random states."""
    robot = two_link.copy()
    robot.model.armature = np.array([0.3, 0.1])
    robot.data = robot.model.createData()
    reg = FrictionAwareRegressor(closed_form, rotor_inertia=True, coulomb_smoothing=EPS)
    theta = reg.true_parameters(robot, CICESE_TWO_LINK_FRICTION)
    np.testing.assert_allclose(theta[5:], [2.288, 0.175, 7.17, 1.734, 0.3, 0.1])
    for q, v, a in random_states(robot, 100, rng):
        tau = _plant_torque(robot, CICESE_TWO_LINK_FRICTION, q, v, a)
        assert np.max(np.abs(reg.matrix(q, v, a) @ theta - tau)) <= 1e-9
    # batched (T, n, p) form equals the single ones
    states = list(random_states(robot, 7, rng))
    qs, vs, as_ = (np.array(x) for x in zip(*states))
    np.testing.assert_allclose(reg.matrix(qs, vs, as_),
                               np.stack([reg.matrix(*s) for s in states]), atol=0)


def test_ur5_identity_with_friction_and_rotor_inertia(ur5, ur5_base, rng):
    """UR5: Y θ_aug = RNEA (with armature) + friction at 30 random states (≤ 1e-8 N·m)."""
    friction = JointFriction("viscous+coulomb", viscous=[1.0, 1.2, 0.8, 0.3, 0.3, 0.2],
                             coulomb=[3.0, 4.0, 2.5, 1.0, 1.0, 0.8], smoothing=EPS)
    reg = FrictionAwareRegressor(ur5_base, rotor_inertia=True, coulomb_smoothing=EPS)
    theta = reg.true_parameters(ur5, friction)
    assert reg.num_parameters == ur5_base.num_parameters + 18
    for q, v, a in random_states(ur5, 30, rng):
        tau = _plant_torque(ur5, friction, q, v, a)
        assert np.max(np.abs(reg.matrix(q, v, a) @ theta - tau)) <= 1e-8


def test_columns_are_per_joint_and_named(closed_form):
    """Each appended column is non-zero on its own joint's row only; names like joint1.viscous."""
    reg = FrictionAwareRegressor(closed_form, rotor_inertia=True)
    y = reg.matrix(np.array([0.3, 0.2]), np.array([0.5, -0.7]), np.array([1.1, 2.0]))
    extra = y[:, 5:]
    np.testing.assert_allclose(extra, [[0.5, 0, np.tanh(50.0), 0, 1.1, 0],
                                       [0, -0.7, 0, np.tanh(-70.0), 0, 2.0]])
    assert reg.parameter_names[5:] == ["joint1.viscous", "joint2.viscous", "joint1.coulomb",
                                       "joint2.coulomb", "joint1.rotor_inertia",
                                       "joint2.rotor_inertia"]
    assert isinstance(reg, Regressor) and reg.friction_slice == slice(5, 11)


def _central_difference(reg, trajectory, t, h=1e-6):
    sp, sm = trajectory.evaluate(t + h), trajectory.evaluate(t - h)
    return (reg.matrix(sp.q, sp.qd, sp.qdd) - reg.matrix(sm.q, sm.qd, sm.qdd)) / (2 * h)


def test_rate_columns_against_central_difference_on_t1(closed_form):
    """Ẏ of every column (base and appended) = [Y(t+h) − Y(t−h)]/2h along T1 at 400 times
    in [0, 10] s, including the zero crossings of q̇_d where tanh(q̇_d/ε)' peaks (|·| ~ 1e2/s)."""
    traj = paper_trajectory("T1")
    reg = FrictionAwareRegressor(closed_form, rotor_inertia=True, coulomb_smoothing=EPS)
    t = np.linspace(0.05, 10.0, 400)
    s = traj.evaluate(t)
    exact = reg.time_derivative(s.q, s.qd, s.qdd, s.qddd)
    numeric = _central_difference(reg, traj, t)
    scale = np.abs(exact).max(axis=0) + 1.0
    assert np.max(np.abs(exact - numeric) / scale) <= 1e-5
    assert np.abs(exact[:, :, 7:9]).max() > 50.0      # the Coulomb columns' rate was exercised


def test_rate_columns_against_central_difference_on_home_trajectory(ur5, ur5_base):
    """UR5 home trajectory: appended Ẏ columns (exact) and base (q-difference) against a
    central difference in time at 40 times (relative ≤ 1e-5 of each column's peak)."""
    lo, hi = ur5.position_limits
    traj = home_trajectory(ur5.home_posture(), lo, hi)
    reg = FrictionAwareRegressor(ur5_base, rotor_inertia=True, coulomb_smoothing=EPS)
    t = np.linspace(0.1, 6.0, 40)
    s = traj.evaluate(t)
    exact = reg.time_derivative(s.q, s.qd, s.qdd, s.qddd)
    numeric = _central_difference(reg, traj, t)
    scale = np.abs(exact).max(axis=0) + 1.0
    assert np.max(np.abs(exact - numeric) / scale) <= 1e-5


def test_fast_along_trajectory_equals_slow_path(ur5, ur5_base):
    """along_trajectory on a uniform grid (base's 4th-order difference path) equals matrix()
    and time_derivative() point by point: Y exactly, Ẏ to 1e-6 relative."""
    lo, hi = ur5.position_limits
    traj = home_trajectory(ur5.home_posture(), lo, hi)
    reg = FrictionAwareRegressor(ur5_base, coulomb_smoothing=EPS)
    t = np.linspace(1.0, 1.2, 81)                   # h = 2.5 ms
    y, y_dot = reg.along_trajectory(traj, t)
    s = traj.evaluate(t)
    np.testing.assert_allclose(y, reg.matrix(s.q, s.qd, s.qdd), rtol=0, atol=1e-12)
    slow = reg.time_derivative(s.q, s.qd, s.qdd, s.qddd)
    assert np.max(np.abs(y_dot - slow)) <= 1e-6 * (np.abs(slow).max() + 1.0)
    # the appended part is the exact one, bit for bit
    np.testing.assert_array_equal(y_dot[..., reg.friction_slice],
                                  slow[..., reg.friction_slice])


def test_two_link_along_trajectory_equals_generic(closed_form):
    """Closed-form base: along_trajectory = the generic path (matrix + derivative, unmemoised)."""
    reg = FrictionAwareRegressor(closed_form)
    traj = paper_trajectory("T1")
    t = np.linspace(0, 2, 41)
    y, y_dot = reg.along_trajectory(traj, t)
    y2, y_dot2 = Regressor._along_trajectory(reg, traj, t)
    np.testing.assert_array_equal(y, y2)
    np.testing.assert_array_equal(y_dot, y_dot2)
    y0, yd0 = reg.along_trajectory(traj, 0.5)
    assert y0.shape == (2, 9) and yd0.shape == (2, 9)


def test_adaptive_oft_runs_with_the_wrapper(closed_form):
    """AdaptiveOFT accepts the wrapper: θ̂(0) is returned by parameter_estimate at t = 0."""
    reg = FrictionAwareRegressor(closed_form)
    gains = two_link_preset("recommended")
    from dataclasses import replace
    gains = replace(gains, adaptation_gain=np.concatenate([gains.adaptation_gain,
                                                           [500.0, 50.0, 500.0, 50.0]]))
    theta0 = np.concatenate([[1.0, 2.0, 7.0, 8.0, 2.0], np.zeros(4)])
    c = AdaptiveOFT(reg, paper_trajectory("T1"), gains, theta0)
    ref = c.reference(0.0)
    z = c.initial_state(ref, ref.q)
    np.testing.assert_allclose(c.parameter_estimate(ref, ref.q, z), theta0, atol=1e-12)


def test_armature_columns_are_not_doubled(ur5):
    """rotor_inertia with a base that already carries armature columns is refused."""
    base = BaseParameterRegressor(ur5, include_armature=True, samples=60)
    with pytest.raises(ConfigError, match="already carries armature"):
        FrictionAwareRegressor(base, rotor_inertia=True)
    reg = FrictionAwareRegressor(base)            # armature stays in the base θ
    assert not any(name.endswith("rotor_inertia") for name in reg.parameter_names)


def test_true_parameters_edge_cases(two_link, closed_form):
    """No friction → zeros; a sigmoid plant has no true f_v, f_c (NaN); wrong sizes refused."""
    reg = FrictionAwareRegressor(closed_form)
    np.testing.assert_array_equal(reg.true_parameters(two_link)[5:], np.zeros(4))
    with pytest.raises(ConfigError, match="7 joints"):
        reg.true_parameters(two_link, PANDA_SIGMOID_FRICTION)
    sig = JointFriction("sigmoid", sigmoid_amplitude=[1, 1], sigmoid_slope=[5, 5],
                        sigmoid_offset=[0, 0])
    assert np.all(np.isnan(reg.true_parameters(two_link, sig)[5:]))
    with pytest.raises(ConfigError, match="coulomb_smoothing"):
        FrictionAwareRegressor(closed_form, coulomb_smoothing=0.0)


def test_gain_rule_on_two_link_t1(two_link, closed_form):
    """Γ_f,c,i = 20 · 0.5 · margin_i / sup|Y_c,i|: with margins (64.72, 6.381) N·m and
    sup|q̇_d| = (π/6, π/12) rad/s (T1: c ω), sup tanh = 1 → (1236.0, 243.7, 647.2, 63.81)."""
    traj = paper_trajectory("T1")
    reg = FrictionAwareRegressor(closed_form)
    peaks = friction_column_peaks(reg, traj, 20.0)
    np.testing.assert_allclose(peaks, [[np.pi / 6, np.pi / 12], [1.0, 1.0]], rtol=1e-5)
    peak_tau = np.abs(required_torque(two_link, traj, 20.0, dt=0.01)).max(axis=0)
    gamma = friction_adaptation_gains(two_link.effort_limit, peak_tau, peaks)
    margin = two_link.effort_limit - peak_tau
    np.testing.assert_allclose(gamma, 10.0 * np.concatenate([margin / peaks[0], margin]),
                               rtol=1e-12)
    np.testing.assert_allclose(gamma, [1236.0, 243.7, 647.2, 63.81], rtol=1e-3)


def test_column_peaks_at_zero_duration_and_refused_below(closed_form):
    """Duration 0: one sample at t = 0, where q̇_d(0) = 0 (smooth start) and tanh(0) = 0, so
    both blocks peak at 0. A negative or NaN duration has no sample: a ConfigError naming the
    value (before: None for −1 s, numpy's "cannot convert float NaN to integer" for NaN)."""
    reg = FrictionAwareRegressor(closed_form)
    traj = paper_trajectory("T1")
    np.testing.assert_array_equal(friction_column_peaks(reg, traj, 0.0), np.zeros((2, 2)))
    for bad in (-1.0, float("nan")):
        with pytest.raises(ConfigError, match=r"duration = .* s must be a finite number ≥ 0"):
            friction_column_peaks(reg, traj, bad)


def test_gain_rule_validation():
    with pytest.raises(ConfigError, match="no torque margin"):
        friction_adaptation_gains([10.0, 10.0], [12.0, 1.0], [[1.0, 1.0]])
    with pytest.raises(ConfigError, match="column peaks"):
        friction_adaptation_gains([10.0, 10.0], [1.0, 1.0], [[0.0, 1.0]])
    with pytest.raises(ConfigError, match="share"):
        FrictionGainSizing(share=2.0)
