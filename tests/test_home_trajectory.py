"""The default trajectory of an n-joint arm: inside the limits, at rest at t = 0, exact derivatives."""

from __future__ import annotations

import numpy as np
import pytest

from oft_control import load_robot
from oft_control.errors import ConfigError
from oft_control.trajectory import home_trajectory


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_inside_limits_and_moving(name):
    robot = load_robot(name)
    lower, upper = robot.position_limits
    traj = home_trajectory(robot.home_posture(), lower, upper)
    s = traj.evaluate(np.linspace(0, 30, 6001))
    assert np.all(s.q >= lower + 0.05 - 1e-12) and np.all(s.q <= upper - 0.05 + 1e-12)
    assert np.all(np.ptp(s.q[s.q.shape[0] // 10:], axis=0) > 0.1)     # every joint moves
    np.testing.assert_allclose(s.q[0], traj.offset)
    np.testing.assert_allclose(np.abs(s.qd[0]) + np.abs(s.qdd[0]), 0.0, atol=1e-15)


def test_home_moved_inside_narrow_limits():
    # Joint 2: range 0.3 rad → amplitude 0.1 (= 0.15 − margin), home 1.0 clipped to 0.25.
    traj = home_trajectory([0.0, 1.0], [-3.0, 0.0], [3.0, 0.3], amplitude=0.2)
    np.testing.assert_allclose(traj.amplitudes.sum(axis=1), [0.2, 0.1])
    np.testing.assert_allclose(traj.offset, [0.0, 0.15])
    s = traj.evaluate(np.linspace(0, 20, 4001))
    assert s.q[:, 1].min() >= 0.05 - 1e-12 and s.q[:, 1].max() <= 0.25 + 1e-12


def test_derivatives_match_central_differences():
    traj = home_trajectory(np.zeros(3), -np.ones(3) * 3, np.ones(3) * 3)
    t, h = np.linspace(0.2, 5.0, 17), 1e-5
    s, sp, sm = traj.evaluate(t), traj.evaluate(t + h), traj.evaluate(t - h)
    for low, high in (("q", "qd"), ("qd", "qdd"), ("qdd", "qddd")):
        numeric = (getattr(sp, low) - getattr(sm, low)) / (2 * h)
        np.testing.assert_allclose(getattr(s, high), numeric, rtol=1e-6, atol=1e-6)


def test_bad_requests():
    with pytest.raises(ConfigError, match="amplitude"):
        home_trajectory([0.0], [-1.0], [1.0], amplitude=-0.1)
    with pytest.raises(ConfigError, match="too small"):
        home_trajectory([0.0], [-0.04], [0.04])
