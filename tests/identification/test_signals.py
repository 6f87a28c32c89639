"""Independent truths for the building blocks: the Fourier series against finite
differences, the filters against analytic derivatives, the log-Cholesky map against the
pseudo-inertia's definition, and the model against RNEA."""

from __future__ import annotations

import numpy as np
import pytest

from oft_control.identification import inertia as lc
from oft_control.identification.filtering import filter_log
from oft_control.identification.fourier import (FourierTrajectory, read_trajectory_csv,
                                                write_trajectory_csv)
from oft_control.identification.log import TorqueLog
from oft_control.identification.model import IdentificationModel

from .conftest import ARMATURE, FRICTION, two_link_trajectory


def test_fourier_derivatives_match_central_differences():
    """q̇, q̈, q⃛ of the series equal central differences of q, q̇, q̈ to 1e-6."""
    traj = two_link_trajectory()
    t, h = np.linspace(0.1, 7.9, 41), 1e-5
    s, sp, sm = traj.evaluate(t), traj.evaluate(t + h), traj.evaluate(t - h)
    for low, high in (("q", "qd"), ("qd", "qdd"), ("qdd", "qddd")):
        fd = (getattr(sp, low) - getattr(sm, low)) / (2 * h)
        np.testing.assert_allclose(fd, getattr(s, high), atol=1e-6 * (1 + np.abs(fd).max()))


def test_fourier_at_rest_starts_at_rest_and_repeats():
    """q(0) = q0, q̇(0) = q̈(0) = 0, and q(T) = q(0) after one period."""
    traj = two_link_trajectory()
    s0 = traj.evaluate(0.0)
    np.testing.assert_allclose(s0.q, traj.offset, atol=1e-15)
    np.testing.assert_allclose(s0.qd, 0.0, atol=1e-14)
    np.testing.assert_allclose(s0.qdd, 0.0, atol=1e-13)
    np.testing.assert_allclose(traj.evaluate(traj.period).q, traj.offset, atol=1e-12)
    assert FourierTrajectory.from_dict(traj.to_dict()).to_dict() == traj.to_dict()


def test_trajectory_csv_round_trip(tmp_path):
    """write_trajectory_csv → read_trajectory_csv: the samples of q_d at 100 Hz, to 1e-11."""
    traj = two_link_trajectory()
    path = write_trajectory_csv(tmp_path / "e.csv", traj, ["joint1", "joint2"], 2.0, 100.0)
    assert path.read_text().splitlines()[0] == "t,q_joint1,q_joint2"
    t, q = read_trajectory_csv(path, ["joint1", "joint2"])
    assert t.size == 201 and t[-1] == pytest.approx(2.0)
    np.testing.assert_allclose(q, traj.evaluate(t).q, atol=1e-11)


def test_filters_recover_analytic_derivatives_of_a_clean_log():
    """On an exact 1 kHz log of the series, q̇ and q̈ after filtering match the analytic
    ones to 1e-4 rad/s and 3e-3 rad/s² (their content, < 1 Hz, is far below 5 Hz)."""
    traj = two_link_trajectory()
    t = np.arange(4000) / 1000.0
    s = traj.evaluate(t)
    log = TorqueLog(t, s.q, np.zeros_like(s.q), ("joint1", "joint2"))
    f = filter_log(log, 5.0)
    inner = slice(f.edge_samples, -f.edge_samples)
    np.testing.assert_allclose(f.dq[inner], s.qd[inner], atol=1e-4)
    np.testing.assert_allclose(f.ddq[inner], s.qdd[inner], atol=3e-3)


def test_an_uneven_log_is_resampled():
    """Jittered sample times (±30 %): resampled onto the median step; q̇ still within 1e-3."""
    traj = two_link_trajectory()
    rng = np.random.default_rng(0)
    t = np.cumsum(1e-3 * (1 + 0.3 * rng.uniform(-1, 1, 4000)))
    s = traj.evaluate(t)
    f = filter_log(TorqueLog(t, s.q, np.zeros_like(s.q), ("joint1", "joint2")), 5.0)
    assert f.resampled
    inner = slice(f.edge_samples, -f.edge_samples)
    np.testing.assert_allclose(f.dq[inner], traj.evaluate(f.t).qd[inner], atol=1e-3)


def test_log_cholesky_round_trip_and_consistency():
    """π → x → π is exact (1e-12) on real links; any x gives J ≻ 0 and principal moments
    that satisfy the triangle inequality."""
    from oft_control.model.catalog import load_robot

    pi = load_robot("two_link").standard_parameters()
    for b in range(2):
        p = pi[10 * b:10 * b + 10]
        np.testing.assert_allclose(lc.from_log_cholesky(lc.to_log_cholesky(p)), p, atol=1e-12)
    rng = np.random.default_rng(1)
    x = rng.normal(0, 1, (50, 10))
    many = lc.from_log_cholesky_many(x)
    for xi, p in zip(x, many):
        np.testing.assert_allclose(lc.from_log_cholesky(xi), p, rtol=1e-12, atol=1e-14)
        assert lc.consistency_margin(p) > 0 and p[0] > 0
        j = lc.pseudo_inertia(p)
        com = p[1:4] / p[0]
        inertia_c = (np.trace(j[:3, :3]) * np.eye(3) - j[:3, :3]) - p[0] * (
            com @ com * np.eye(3) - np.outer(com, com))
        moments = np.linalg.eigvalsh(inertia_c)
        assert moments.min() > 0
        assert moments[0] + moments[1] >= moments[2] * (1 - 1e-9)


def test_model_times_truth_is_inverse_dynamics_plus_friction(two_link):
    """Y(q, q̇, q̈) θ_true = RNEA (with armature) + f_v q̇ + f_c tanh(q̇/ε), to 1e-9 N·m."""
    model = IdentificationModel(two_link, ("viscous", "coulomb", "offset"), armature=True)
    theta = model.theta(two_link, FRICTION, armature=ARMATURE)
    plant = two_link.copy()
    plant.model.armature[:] = ARMATURE
    rng = np.random.default_rng(2)
    q, v, a = (rng.uniform(-2, 2, (20, 2)) for _ in range(3))
    expected = np.array([plant.inverse_dynamics(*s) for s in zip(q, v, a)]) + FRICTION.torque(v)
    np.testing.assert_allclose(model.matrix(q, v, a) @ theta, expected, atol=1e-9)
    assert model.parameter_names[-1] == "joint2.offset"


def test_logged_velocities_are_used():
    """With dq_ columns the filtered q̇ is the logged one (a velocity 1 % off the true one
    shows up as 1 % off, which a derivative of q would not show) and q̈ its derivative."""
    traj = two_link_trajectory()
    t = np.arange(4000) / 1000.0
    s = traj.evaluate(t)
    log = TorqueLog(t, s.q, np.zeros_like(s.q), ("joint1", "joint2"), dq=1.01 * s.qd)
    f = filter_log(log, 5.0)
    inner = slice(f.edge_samples, -f.edge_samples)
    np.testing.assert_allclose(f.dq[inner], 1.01 * s.qd[inner], atol=1e-4)
    np.testing.assert_allclose(f.ddq[inner], 1.01 * s.qdd[inner], atol=3e-3)
