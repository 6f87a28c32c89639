"""`identify` on logs whose truth is known: what it finds, what it reports, what it refuses."""

from __future__ import annotations

import numpy as np
import pytest

from oft_control.errors import ConfigError
from oft_control.identification import inertia as lc
from oft_control.identification.model import IdentificationModel
from oft_control.identification.pipeline import IdentifyOptions, identify
from oft_control.identification.report import format_report, report_dict

from .conftest import ARMATURE, FRICTION, synthetic_log, two_link_trajectory

OPTIONS = IdentifyOptions(armature=True)


@pytest.fixture(scope="module")
def found(two_link):
    log = synthetic_log(two_link, two_link_trajectory(), duration=8.0, rate=500.0,
                        position_noise=1e-5, counts=2 ** 20, torque_noise=0.05, seed=3)
    truth = IdentificationModel(two_link, OPTIONS.friction, True).theta(
        two_link, FRICTION, armature=ARMATURE)
    return identify(log, two_link, OPTIONS, true_theta=truth)


def test_friction_and_armature_are_recovered(found):
    """f_v within 2 %, f_c and the identifiable J_m (joint 2) within 1 % of the truth, from
    the consistent fit; its links stay physical (pseudo-inertias positive definite)."""
    friction = found.identified_friction()
    np.testing.assert_allclose(friction.viscous, FRICTION.viscous, rtol=0.02)
    np.testing.assert_allclose(friction.coulomb, FRICTION.coulomb, rtol=0.01)
    assert found.identified_armature()[1] == pytest.approx(ARMATURE[1], rel=0.01)
    assert found.folded_armature() == ["joint1"]
    full = found.consistent.full_parameters
    assert min(lc.consistency_margin(full[10 * b:10 * b + 10]) for b in range(2)) > 0


def test_held_out_torque_error(found):
    """In the norm the held-out torque sees, both fits are within 0.5 % of the truth, the
    catalogue URDF (no friction, no armature) 3 % off or worse; against the filtered torque the fits'
    RMS error is below 0.03 N·m (noise 0.05 N·m white, filtered to 5 Hz of 250)."""
    for name in ("least squares", "consistent fit"):
        assert np.all(found.truth_error[name] < 0.005), found.truth_error[name]
        assert np.all(found.rms_filtered[name] < 0.03), found.rms_filtered[name]
    assert np.all(found.truth_error["catalogue URDF"] > 0.03)


def test_the_measured_torque_is_predicted_to_the_noise(found):
    """The log's τ is the model + 0.05 N·m of white noise, with Coulomb reversals of 2 f_c =
    6 and 2 N·m (ε = 0.01 rad/s) whose content lies far above L's 5 Hz: the true θ and both
    fits predict the measured held-out τ to within 5 % of the noise (friction columns on q̇,
    not through L), while the band-limited L Y θ misses the reversals (> 2 × the noise)."""
    _, measured, _ = found.held_out()
    for name in ("true θ", "least squares", "consistent fit"):
        assert np.all(np.abs(found.rms[name] / 0.05 - 1) < 0.05), (name, found.rms[name])
        band = np.sqrt(np.mean((measured - found.predictions_filtered[name]) ** 2, axis=0))
        assert np.all(band > 2 * 0.05), (name, band)
    assert "true θ" not in found.truth_error


def test_report_names_the_poorly_excited_parameters(found):
    """The centre-of-mass offsets across the links (truly 0) have σ/|θ| ≫ 10 %."""
    assert set(found.poorly_excited) == {"joint1.mcz", "joint2.mcz"}
    text = format_report(found)
    assert "poorly excited (σ/|θ| > 10 %): joint1.mcz, joint2.mcz" in text
    assert "held-out RMS torque error per joint" in text
    doc = report_dict(found)
    assert doc["poorly_excited"] == ["joint1.mcz", "joint2.mcz"]
    assert len(doc["theta_consistent"]) == found.model.num_parameters


def test_the_split_is_in_time(found):
    """Default holdout 0.3: the held-out samples are the last 30 % of the kept span."""
    t, measured, smooth = found.held_out()
    kept = found.filtered.kept(found.filtered.t)
    assert t[0] == pytest.approx(kept[0] + 0.7 * (kept[-1] - kept[0]), abs=2e-3)
    assert measured.shape == smooth.shape == (t.size, 2)


def test_regularisation_keeps_what_the_data_cannot_see(found, two_link):
    """Joint 1's J_m and link 1's inertia about its axis enter the torque only as a sum:
    the consistent fit leaves the split at the URDF's (J_m = 0) and their sum at the data's."""
    assert found.identified_armature()[0] < 1e-6


def test_bad_options_are_refused(two_link):
    log = synthetic_log(two_link, two_link_trajectory(), duration=2.0, rate=500.0)
    with pytest.raises(ConfigError, match="holdout"):
        IdentifyOptions(holdout=1.5)
    with pytest.raises(ConfigError, match="cut-off 400"):
        identify(log, two_link, IdentifyOptions(cutoff_hz=400.0))
    with pytest.raises(ConfigError, match="friction columns"):
        IdentificationModel(two_link, ("stiction",))


def test_a_friction_preset_for_another_arm_is_refused(two_link):
    log = synthetic_log(two_link, two_link_trajectory(), duration=2.0, rate=500.0)
    with pytest.raises(ConfigError, match="panda_sigmoid' has 7 joints"):
        identify(log, two_link, IdentifyOptions(compare_friction="panda_sigmoid"))


def test_every_blas_is_single_threaded_during_the_fit():
    """In a fresh process where scipy is not yet loaded (numpy's OpenBLAS is; a second run,
    when the first filled the robot cache, which loads scipy), every BLAS library loaded when
    the consistent fit starts — scipy's own OpenBLAS too — runs 1 thread: threadpoolctl
    limits only what is loaded when it is entered (2 threads made the Panda fit 3-4 × slower
    on a loaded 2-core machine)."""
    import subprocess
    import sys

    code = """
import numpy as np, threadpoolctl
from oft_control.identification import pipeline
from oft_control.identification.log import TorqueLog
from oft_control.model.catalog import load_robot
robot = load_robot("two_link", effort_limit=(400.0, 80.0))
t = np.arange(600) / 200.0
q = np.column_stack([0.6 + 0.4 * np.sin(1.3 * t), 0.3 + 0.3 * np.sin(2.1 * t + 0.5)])
v = np.gradient(q, t, axis=0)
a = np.gradient(v, t, axis=0)
tau = np.array([robot.inverse_dynamics(*x) for x in zip(q, v, a)])
import sys
before = "scipy.linalg" in sys.modules
seen, real = [], pipeline.consistent_fit
def spy(*args, **kwargs):
    seen.extend(i["num_threads"] for i in threadpoolctl.threadpool_info()
                if i["user_api"] == "blas")
    return real(*args, **kwargs)
pipeline.consistent_fit = spy
pipeline.identify(TorqueLog(t, q, tau, tuple(robot.joint_names)), robot)
print(before, seen)
"""
    for _ in range(2):
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             timeout=120)
        assert out.returncode == 0, out.stderr[-2000:]
        before, threads = out.stdout.strip().splitlines()[-1].split(" ", 1)
        if before == "False":
            break
    assert before == "False", "scipy was loaded before identify: the check would be vacuous"
    threads = eval(threads)
    assert threads and all(n == 1 for n in threads), threads
