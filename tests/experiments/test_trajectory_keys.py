"""Experiment files' [trajectory] keys: file (its digest in the run's), waypoints, home, amplitude."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from oft_control.errors import ConfigError
from oft_control.experiments.build import build_experiment_run
from oft_control.experiments.spec import expand_runs, load_experiment
from oft_control.trajectory_file import SplineTrajectory

ROOT = Path(__file__).resolve().parents[2]

DOC = """
[experiment]
name = "mine"

[robot]
name = "{robot}"

[trajectory]
{trajectory}

[simulation]
duration = 1.0

[[controllers]]
name = "adaptive_oft"
"""


def experiment(tmp_path: Path, trajectory: str, robot: str = "two_link"):
    path = tmp_path / "exp.toml"
    path.write_text(DOC.format(robot=robot, trajectory=trajectory))
    return load_experiment(path)


def test_a_csv_next_to_the_file_is_read_and_its_digest_is_the_runs(tmp_path):
    """file = "rec.csv" is relative to the experiment file; editing the CSV changes the run's
    digest (the samples decide the run), and the run is built on the fitted trajectory."""
    csv = tmp_path / "rec.csv"
    csv.write_text("t,q_joint1,q_joint2\n0,1.0,0.5\n0.5,1.1,0.45\n1,1.0,0.5\n")
    spec = experiment(tmp_path, 'file = "rec.csv"\nsmoothing = 0')
    run = expand_runs(spec)[0]
    assert list(run.inputs["trajectory_files"]) == [str(csv.resolve())]
    built = build_experiment_run(run, spec.source)
    traj = built.controller.trajectory
    assert isinstance(traj, SplineTrajectory)
    np.testing.assert_allclose(traj.evaluate(0.5).q, [1.1, 0.45], atol=1e-12)
    before = run.digest()
    csv.write_text("t,q_joint1,q_joint2\n0,1.0,0.5\n0.5,1.2,0.45\n1,1.0,0.5\n")
    assert expand_runs(spec)[0].digest() != before


def test_inline_waypoints_and_the_home_keys(tmp_path):
    """[[trajectory.waypoints]] tables; home and amplitude reach the home trajectory of my_arm
    (its offset is the given home posture, its amplitude 0.1 rad: 0.7 A + 0.3 A)."""
    spec = experiment(tmp_path, "[[trajectory.waypoints]]\nt = 0.0\nq = [1.0, 0.5]\n"
                                "[[trajectory.waypoints]]\nt = 1.0\nq = [1.1, 0.4]")
    traj = build_experiment_run(expand_runs(spec)[0], spec.source).controller.trajectory
    np.testing.assert_allclose(traj.evaluate(1.0).q, [1.1, 0.4], atol=1e-12)
    urdf = ROOT / "examples/my_arm/urdf/my_arm.urdf"
    spec = experiment(tmp_path, "home = [0.3, -0.6, 0.0]\namplitude = 0.1", robot=str(urdf))
    traj = build_experiment_run(expand_runs(spec)[0], spec.source).controller.trajectory
    np.testing.assert_allclose(traj.offset, [0.3, -0.6, 0.0])
    np.testing.assert_allclose(traj.amplitudes.sum(axis=1), 0.1)


@pytest.mark.parametrize("trajectory, message", [
    ('name = "T1"\nfile = "x.csv"', "give one of name, file and waypoints"),
    ('file = "x.csv"\namplitude = 0.3', "trajectory.amplitude: applies to the 'home' trajectory"),
    ('name = "T1"\nsmoothing = 0.1', "trajectory.smoothing: applies to a file or waypoints"),
    ("waypoints = [{t = 0.0}]", r"waypoints\[0\] = \{'t': 0.0\}: expected t = a number"),
    ('file = "missing.csv"', "missing.csv' cannot be read"),
    ('name = "rec.csv"', r"trajectory.name = 'rec.csv': a trajectory file is given as file ="),
])
def test_bad_trajectory_tables_name_the_key(tmp_path, trajectory, message):
    with pytest.raises(ConfigError, match=message):
        expand_runs(experiment(tmp_path, trajectory))
