"""Y_d and Ẏ_d precomputed on the simulator's uniform grid (4th-order difference in time)."""

import numpy as np

from oft_control.regressor.base_parameters import BaseParameterRegressor
from oft_control.trajectory import home_trajectory, paper_trajectory


def test_grid_derivative_matches_the_exact_form_on_the_two_link_urdf(two_link):
    """On a 0.5 ms grid over 6 s of T3, Ẏ_d agrees with `time_derivative` to ≤ 1e-8 relative."""
    reg = BaseParameterRegressor(two_link)
    traj = paper_trajectory("T3")
    t = np.linspace(0.0, 6.0, 12001)
    y, y_dot = reg.along_trajectory(traj, t)
    pick = np.arange(0, t.size, 397)
    s = traj.evaluate(t[pick])
    exact = reg.time_derivative(s.q, s.qd, s.qdd, s.qddd)
    assert np.abs(y_dot[pick] - exact).max() <= 1e-8 * np.abs(exact).max()
    np.testing.assert_array_equal(y[pick], reg.matrix(s.q, s.qd, s.qdd))


def test_grid_derivative_on_ur5_home_trajectory():
    """UR5, home trajectory, 0.5 ms grid over 4 s: ≤ 1e-8 relative to the exact form."""
    from oft_control.model.catalog import load_robot
    ur5 = load_robot("ur5")
    reg = BaseParameterRegressor(ur5)
    traj = home_trajectory(ur5.home_posture(), *ur5.position_limits)
    t = np.linspace(0.0, 4.0, 8001)
    _, y_dot = reg.along_trajectory(traj, t)
    pick = np.arange(0, t.size, 499)
    s = traj.evaluate(t[pick])
    exact = reg.time_derivative(s.q, s.qd, s.qdd, s.qddd)
    assert np.abs(y_dot[pick] - exact).max() <= 1e-8 * np.abs(exact).max()


def test_non_uniform_grid_uses_the_exact_form(two_link):
    """A non-uniform time array falls back to `time_derivative` (identical values)."""
    reg = BaseParameterRegressor(two_link)
    traj = paper_trajectory("T1")
    t = np.array([0.0, 0.1, 0.3, 0.7, 1.5, 3.1])
    _, y_dot = reg.along_trajectory(traj, t)
    s = traj.evaluate(t)
    np.testing.assert_array_equal(y_dot, reg.time_derivative(s.q, s.qd, s.qdd, s.qddd))


def test_along_trajectory_keeps_its_last_result_per_regressor(two_link):
    """The second call on the same trajectory and grid returns the same (read-only) arrays;
    another grid, another trajectory or another regressor object computes afresh, and a
    pickled regressor does not carry the arrays (a 20 s UR5 grid holds ≈ 140 MB)."""
    import pickle

    reg = BaseParameterRegressor(two_link)
    pickled_before = len(pickle.dumps(reg))
    t = np.linspace(0.0, 2.0, 4001)
    y, y_dot = reg.along_trajectory(paper_trajectory("T1"), t)
    again = reg.along_trajectory(paper_trajectory("T1"), t.copy())
    assert again[0] is y and again[1] is y_dot
    assert not y.flags.writeable and not y_dot.flags.writeable
    other_grid = reg.along_trajectory(paper_trajectory("T1"), t[:2001])
    assert other_grid[0] is not y and other_grid[0].shape[0] == 2001
    other_traj, _ = reg.along_trajectory(paper_trajectory("T2"), t)
    assert np.abs(other_traj - y).max() > 1e-3
    fresh, fresh_dot = BaseParameterRegressor(two_link).along_trajectory(paper_trajectory("T1"), t)
    np.testing.assert_array_equal(fresh, y)
    np.testing.assert_array_equal(fresh_dot, y_dot)
    assert len(pickle.dumps(reg)) < pickled_before + 1000      # Pinocchio data: a few bytes
    reg.forget_trajectory()
    assert reg.along_trajectory(paper_trajectory("T1"), t)[0] is not y
