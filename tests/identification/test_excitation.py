"""`design_excitation`: better conditioned than `home`, within the limits it was given."""

from __future__ import annotations

import numpy as np

from oft_control.identification.excitation import design_excitation, regressor_condition
from oft_control.identification.model import IdentificationModel


def test_two_link_design_is_better_conditioned_and_within_limits(two_link):
    """A 3-harmonic design on the two-link arm (limits (400, 80) N·m): cond of the
    base + friction regressor below the home trajectory's, and on a 20× finer grid than the
    optimizer's the positions, velocities (0.8 × limit) and rigid-body torques (0.8 × limit)
    stay within 2 % of their bounds (the constraints hold exactly on the coarse grid)."""
    design = design_excitation(two_link, period=4.0, harmonics=3, points=30,
                               max_iterations=15, duration=8.0)
    assert design.condition_number < design.home_condition_number
    assert design.constraint_margin >= 0
    traj = design.trajectory
    t = np.linspace(0, traj.period, 600)
    s = traj.evaluate(t)
    lower, upper = two_link.position_limits
    assert np.all(s.q >= lower + 0.1 - 0.02) and np.all(s.q <= upper - 0.1 + 0.02)
    assert np.all(np.abs(s.qd) <= 1.02 * 0.8 * two_link.model.velocityLimit)
    tau = np.array([two_link.inverse_dynamics(*x) for x in zip(s.q, s.qd, s.qdd)])
    assert np.all(np.abs(tau) <= 1.02 * 0.8 * two_link.effort_limit)
    np.testing.assert_allclose(traj.evaluate(0.0).qd, 0.0, atol=1e-12)
    model = IdentificationModel(two_link)
    grid = np.linspace(0, 8.0, 60, endpoint=False)
    assert regressor_condition(model, traj, grid) == design.condition_number
