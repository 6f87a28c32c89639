"""A user's trajectory from a CSV or TOML waypoints: the fit, its derivatives, its checks."""

from __future__ import annotations

import logging
import pickle

import numpy as np
import pytest

from oft_control.errors import ConfigError, InfeasibleTrajectoryError
from oft_control.experiments.run_spec import RunSpec, build_run, run
from oft_control.trajectory import home_trajectory
from oft_control.trajectory_file import (fit_spline, load_trajectory_file,
                                         trajectory_file_digests, trajectory_from_dict)

JOINTS = ("joint1", "joint2")
T_END = 4.0


def at_rest_motion(t):
    """q(t) = b + A (1 − cos 2πt/T)²/4 (rad): at rest to the jerk at t = 0 and t = T, link 2
    kept vertical (q1 + q2 = π/2 − 0.1 w) so the two-link arm can follow it under (150, 15)."""
    w = (1 - np.cos(2 * np.pi * np.clip(t, 0, T_END) / T_END)) ** 2 / 4
    return np.stack([np.pi / 3 + 0.25 * w, np.pi / 6 - 0.35 * w], axis=1)


def at_rest_jerk(t):
    """d³q/dt³ of `at_rest_motion`, closed form (rad/s³)."""
    x, k = 2 * np.pi * t / T_END, 2 * np.pi / T_END
    # w = (1 − cos x)²/4 = 3/8 − cos x/2 + cos 2x/8  ⇒  w''' = k³ (−sin x/2 + sin 2x)
    w3 = k ** 3 * (-np.sin(x) / 2 + np.sin(2 * x))
    return np.stack([0.25 * w3, -0.35 * w3], axis=1)


def load_csv_samples(path):
    """The positions of a CSV written by `write_csv` (numpy's reader: independent of ours)."""
    return np.loadtxt(path, delimiter=",", skiprows=1)[:, 1:]


def write_csv(path, t, q, header="t,q_joint1,q_joint2", digits=9):
    rows = "\n".join(f"{a:.6f}," + ",".join(f"{x:.{digits}f}" for x in row)
                     for a, row in zip(t, q))
    path.write_text(header + "\n" + rows + "\n")
    return path


def test_csv_round_trip_within_tolerance_and_derivatives_by_finite_differences(tmp_path):
    """A clean 200 Hz CSV: the default fit (least squares, knots 0.1 s apart) is within
    1e-6 rad of every sample; q̇, q̈, q⃛ agree with central differences of the fit to 1e-6
    (relative to their peaks), and q⃛ with the closed-form jerk of the motion to 1e-3 rel."""
    t = np.linspace(0, T_END, 801)
    traj = load_trajectory_file(write_csv(tmp_path / "clean.csv", t, at_rest_motion(t)), JOINTS)
    assert traj.fit["method"] == "least squares" and traj.fit["smoothing_s"] == 0.1
    assert traj.fit["max_deviation_rad"] < 1e-6
    np.testing.assert_allclose(traj.evaluate(t).q, at_rest_motion(t), atol=1e-6)
    tt, h = np.linspace(0.05, T_END - 0.05, 61), 1e-5
    s, sp, sm = traj.evaluate(tt), traj.evaluate(tt + h), traj.evaluate(tt - h)
    for low, high in (("q", "qd"), ("qd", "qdd"), ("qdd", "qddd")):
        numeric = (getattr(sp, low) - getattr(sm, low)) / (2 * h)
        peak = np.abs(getattr(s, high)).max()
        assert np.abs(getattr(s, high) - numeric).max() < 1e-6 * peak, high
    jerk = at_rest_jerk(tt)
    assert np.abs(s.qddd - jerk).max() < 1e-3 * np.abs(jerk).max()


def test_waypoints_are_interpolated_and_the_ends_are_at_rest_and_held():
    """smoothing = 0: the spline passes through every waypoint (1e-12 rad); q̇ = q̈ = q⃛ = 0
    at both ends; before 0 and after the last waypoint the posture is held, and q, q̇, q̈, q⃛
    are continuous across the last waypoint (over ±1 µs: q, q̇ within 1e-9, q̈ 1e-6, q⃛
    1e-3 rad/s³, while the jerk inside is ≥ 0.1 rad/s³)."""
    t = np.array([0.0, 1.0, 2.5, 3.0])
    q = np.array([[0.0, 0.1], [0.4, -0.2], [0.3, 0.5], [0.1, 0.0]])
    traj = fit_spline(t, q, JOINTS)
    assert traj.fit["method"] == "interpolation"
    np.testing.assert_allclose(traj.evaluate(t).q, q, atol=1e-12)
    ends = traj.evaluate(np.array([0.0, 3.0]))
    for d in (ends.qd, ends.qdd, ends.qddd):
        np.testing.assert_allclose(d, 0.0, atol=1e-9)
    a, b = traj.evaluate(3.0 - 1e-6), traj.evaluate(3.0 + 1e-6)
    for x, y, tol in ((a.q, b.q, 1e-9), (a.qd, b.qd, 1e-9), (a.qdd, b.qdd, 1e-6),
                      (a.qddd, b.qddd, 1e-3)):       # a jerk step would be ≈ 1 rad/s³
        np.testing.assert_allclose(x, y, atol=tol)
    assert np.abs(traj.evaluate(1.0).qddd).max() > 0.1
    np.testing.assert_allclose(traj.evaluate(10.0).q, q[-1], atol=1e-12)
    np.testing.assert_allclose(traj.evaluate(-1.0).q, q[0], atol=1e-12)


def test_pickle_and_dict_round_trips_evaluate_identically():
    """Worker processes get the same trajectory: pickle and to_dict/from_dict reproduce q⃛;
    a result's config["trajectory"] of a multi-sine comes back as a multi-sine."""
    traj = fit_spline([0.0, 1.0, 2.0], [[0, 0], [0.3, 0.1], [0.0, 0.2]], JOINTS)
    tt = np.linspace(0, 2, 9)
    for copy in (pickle.loads(pickle.dumps(traj)), trajectory_from_dict(traj.to_dict())):
        np.testing.assert_array_equal(copy.evaluate(tt).qddd, traj.evaluate(tt).qddd)
    assert copy.to_dict() == traj.to_dict()
    home = home_trajectory([0.0], [-1.0], [1.0])
    back = trajectory_from_dict(home.to_dict())
    assert type(back) is type(home) and back.to_dict() == home.to_dict()


def test_a_noisy_recording_does_not_saturate_the_law(tmp_path):
    """A 1 kHz recording with 5e-4 rad of noise: the default fit stays within 5e-4 rad of the
    true motion and its jerk within 3 rad/s³ of the true jerk (peak 1.86 rad/s³; interpolating
    the samples gives > 1e5 rad/s³); a 5 s run
    of the two-link arm is never clipped. Interpolating the same samples (smoothing = 0)
    would need > 1e4 N·m and is refused as infeasible."""
    rng = np.random.default_rng(7)
    t = np.arange(0, T_END + 5e-4, 1e-3)
    path = write_csv(tmp_path / "noisy.csv", t,
                     at_rest_motion(t) + rng.normal(0, 5e-4, (t.size, 2)), digits=7)
    traj = load_trajectory_file(path, JOINTS)
    tt = np.linspace(0, T_END, 2001)
    s = traj.evaluate(tt)
    assert np.abs(s.q - at_rest_motion(tt)).max() < 5e-4
    assert np.abs(at_rest_jerk(tt)).max() == pytest.approx(1.86, abs=0.01)
    assert np.abs(s.qddd - at_rest_jerk(tt)).max() < 3.0
    assert np.abs(fit_spline(t, load_csv_samples(path), JOINTS, 0.0).evaluate(tt).qddd).max() > 1e5
    result = run(RunSpec(trajectory=str(path), duration=5.0))
    m = result.metrics()
    assert m["status"] == "ok" and m["saturated_time_s"] == 0.0
    assert result.config["trajectory"]["sources"] == {str(path): trajectory_file_digests(path)[str(path)]}
    with pytest.raises(InfeasibleTrajectoryError, match=r"first over the limit at t = "):
        build_run(RunSpec(trajectory=str(path), duration=5.0, smoothing=0.0))


@pytest.mark.parametrize("rows, message", [
    ("t,q_joint1,q_joint2\n0,0,0\n1,nan,0\n", r"joint1 is nan at t = 1 s \(sample 2\)"),
    ("t,q_joint1,q_joint2\n0,0,0\n1,0,0\n1,0.1,0\n", r"time goes from 1 s to 1 s at sample 3"),
    ("t,q_joint1,q_joint2\n0,0,0\n", r"1 sample\(s\); a trajectory needs at least 2"),
    ("t,q_joint1\n0,0\n1,0\n", r"no column q_joint2; expected a header with t \(s\) and "
                               r"q_joint1, q_joint2"),
    ("t,q_joint1,q_joint2\n0,0,0\n1,abc,0\n", r"line 3, column q_joint1: 'abc' is not a number"),
    ("time,q_joint1,q_joint2\n0,0,0\n1,0,0\n", r"no column t;"),
])
def test_bad_csv_files_are_refused_naming_joint_and_time(tmp_path, rows, message):
    path = tmp_path / "bad.csv"
    path.write_text(rows)
    with pytest.raises(ConfigError, match=message):
        load_trajectory_file(path, JOINTS, smoothing=0.0)


def test_extra_columns_are_ignored_with_a_warning(tmp_path, caplog):
    """Columns other than t and q_<joint> are named in a warning; # comments, blank lines skipped."""
    path = tmp_path / "log.csv"
    path.write_text("# recorded 2026-12-16\nt,q_joint1,tau_joint1,q_joint2\n0,0,5,0\n\n1,0.1,5,0\n")
    with caplog.at_level(logging.WARNING):
        traj = load_trajectory_file(path, JOINTS, smoothing=0.0)
    assert "ignoring the columns tau_joint1" in caplog.text
    np.testing.assert_allclose(traj.evaluate(1.0).q, [0.1, 0.0], atol=1e-12)


def test_limits_are_checked_naming_joint_and_time(tmp_path):
    """Position (±π on the two-link arm) and velocity (10 rad/s) limits of the URDF."""
    path = tmp_path / "far.toml"
    path.write_text("[trajectory]\nwaypoints = [{t = 0.0, q = [0.0, 0.0]}, "
                    "{t = 2.0, q = [3.5, 0.0]}]\n")
    with pytest.raises(ConfigError, match=r"joint1 is above its upper position limit at "
                                          r"t = 1\.\d+ s \(3\.14\d* rad, limit 3\.142 rad\)"):
        build_run(RunSpec(trajectory=str(path), duration=3.0))
    path.write_text("[trajectory]\nwaypoints = [{t = 0.0, q = [0.0, 0.0]}, "
                    "{t = 0.2, q = [3.0, 0.0]}]\n")
    with pytest.raises(ConfigError, match=r"joint1 is faster than its velocity limit at t = 0\.\d+ s"):
        build_run(RunSpec(trajectory=str(path), duration=1.0))


def test_toml_file_with_a_csv_inside_and_its_digests(tmp_path):
    """A TOML file names a CSV relative to itself; both files are digested; smoothing is read."""
    t = np.linspace(0, T_END, 401)
    write_csv(tmp_path / "samples.csv", t, at_rest_motion(t))
    toml = tmp_path / "task.toml"
    toml.write_text('[trajectory]\nfile = "samples.csv"\nsmoothing = 0.2\n')
    traj = load_trajectory_file(toml, JOINTS)
    assert traj.fit["smoothing_s"] == 0.2 and traj.name == "task"
    assert set(traj.sources) == {str(toml), str(tmp_path / "samples.csv")}
    assert set(trajectory_file_digests(toml)) == set(traj.sources)
    with pytest.raises(ConfigError, match="too few for knots 0.004 s apart"):
        load_trajectory_file(toml, JOINTS, smoothing=0.004)
    toml.write_text('[trajectory]\nwaypoints = [{t = 0.0, q = [0.0]}]\n')
    with pytest.raises(ConfigError, match=r"waypoints\[0\]\.q = \[0\.0\]: expected 2 numbers"):
        load_trajectory_file(toml, JOINTS)


def test_a_users_amplitude_is_never_shrunk_silently(caplog):
    """Amplitude 2.5 rad on a joint with a ±2 rad range is reduced to 1.95 rad with a warning
    naming the joint and both values; the default amplitude reduced is only an info line."""
    with caplog.at_level(logging.INFO, logger="oft_control.trajectory"):
        traj = home_trajectory([0.0, 0.0], [-2.0, -9.0], [2.0, 9.0], amplitude=2.5,
                               joint_names=["shoulder", "elbow"])
    np.testing.assert_allclose(traj.amplitudes.sum(axis=1), [1.95, 2.5])
    warned = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warned) == 1 and "shoulder: amplitude 2.5 rad reduced to 1.95 rad" in warned[0].message
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="oft_control.trajectory"):
        home_trajectory([0.0], [-0.1], [0.1], joint_names=["wrist"], requested=False)
    assert [r.levelno for r in caplog.records] == [logging.INFO]


def test_an_edited_trajectory_file_is_another_tuning_task(tmp_path):
    """oft tune resumes a study only for the same task: the file's digest is in its fingerprint."""
    from oft_control.tuning.study import TuneRequest

    path = tmp_path / "task.csv"
    path.write_text("t,q_joint1,q_joint2\n0,1.0,0.5\n1,1.1,0.5\n")
    request = TuneRequest(RunSpec(trajectory=str(path)), trials=1, study_dir=tmp_path / "s")
    before = request.fingerprint()
    assert before["files"]["trajectory"] == trajectory_file_digests(path)
    path.write_text("t,q_joint1,q_joint2\n0,1.0,0.5\n1,1.2,0.5\n")
    assert request.fingerprint() != before


def test_oft_run_says_what_was_fitted_and_names_the_folder_after_the_file(tmp_path, capsys,
                                                                           monkeypatch):
    """`oft run --trajectory FILE --smoothing 0`: the summary's "trajectory fit" row says
    interpolating, 3 samples; the default results folder is named after the file."""
    from oft_control.cli import main

    path = tmp_path / "wave.csv"
    path.write_text("t,q_joint2,q_joint1\n0,0.5236,1.0472\n0.6,0.45,1.15\n1.2,0.5236,1.0472\n")
    monkeypatch.chdir(tmp_path)
    assert main(["run", "--trajectory", str(path), "--smoothing", "0", "--duration", "1.5",
                 "--no-plots"]) == 0
    out = capsys.readouterr().out
    assert "trajectory fit            degree-7 B-spline, interpolating, 3 knots, 3 samples " \
           "over 1.2 s, at rest at both ends" in out
    assert [p.name.startswith("two_link-recommended-wave-")
            for p in (tmp_path / "results").iterdir()] == [True]
