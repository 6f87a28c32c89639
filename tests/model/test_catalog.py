"""load_robot: bundled, example-robot-data and URDF-path models, and the known traps."""

from __future__ import annotations

import re

import numpy as np
import pytest

from oft_control import RobotLoadError, load_robot
from oft_control.errors import ConfigError
from oft_control.model.catalog import available_robots

from urdf_samples import three_link_urdf, write_urdf  # noqa: F401  (write_urdf is a fixture)


def test_two_link_bundled():
    r = load_robot("two_link")
    assert (r.nv, r.source) == (2, "bundled")
    np.testing.assert_allclose(r.effort_limit, [150.0, 15.0])
    np.testing.assert_allclose(r.gravity(np.zeros(2)), [122.625, 24.525], rtol=1e-6)  # docs/theory.md §1


def test_ur5_from_example_robot_data():
    r = load_robot("ur5")
    assert (r.nq, r.nv, r.source) == (6, 6, "example-robot-data")
    np.testing.assert_allclose(r.effort_limit, [150, 150, 150, 28, 28, 28])
    np.testing.assert_allclose(r.home_posture(), [0, -np.pi / 2, np.pi / 2, -np.pi / 2,
                                                  -np.pi / 2, 0])
    assert any((d / "example-robot-data").is_dir() for d in r.package_dirs)


def test_ur3_is_not_the_ur5():
    # example-robot-data 5.0 maps 'ur3' to its UR5 loader; we load ur3_robot.urdf.
    ur3, ur5 = load_robot("ur3"), load_robot("ur5")
    assert ur3.urdf_path.name == "ur3_robot.urdf"
    assert ur3.model.inertias[2].mass == pytest.approx(3.42)   # UR3 upper arm (UR5: 8.393 kg)
    assert ur5.model.inertias[2].mass == pytest.approx(8.393)


def test_panda_fingers_locked_mass_kept():
    import example_robot_data

    r = load_robot("panda")
    full = example_robot_data.load("panda").model
    assert r.nv == 7 and full.nv == 9
    assert set(r.locked_joints) == {"panda_finger_joint1", "panda_finger_joint2"}
    np.testing.assert_allclose(r.effort_limit, [87, 87, 87, 87, 12, 12, 12])
    total = sum(r.model.inertias[j].mass for j in range(1, r.model.njoints))
    total_full = sum(full.inertias[j].mass for j in range(1, full.njoints))
    assert total == pytest.approx(total_full, rel=1e-12)       # fingers became payload of link 7
    np.testing.assert_allclose(r.home_posture(), [0, -0.785398, 0, -2.35619, 0, 1.5707, 0.785398])


def test_floating_base_refused(write_urdf):
    with pytest.raises(RobotLoadError, match="floating-base"):
        load_robot("solo12")
    text = three_link_urdf().replace('type="revolute"', 'type="floating"', 1)
    with pytest.raises(RobotLoadError, match=r"joint 'joint1' is 'floating'"):
        load_robot(write_urdf(text))


def test_bad_effort_limits_refused_unless_supplied(write_urdf):
    # joint1 effort 0, joint2 missing, joint3 fine: one sentence naming each bad joint.
    text = three_link_urdf().replace('effort="40"', 'effort="0"', 1).replace(
        'effort="40" ', "", 1)
    path = write_urdf(text)
    with pytest.raises(RobotLoadError, match=r"joints without a usable effort limit: joint1 = 0 "
                                             r"N·m, joint2 \(missing\); an effort limit must "
                                             r"be finite and > 0 N·m: supply them by name \(oft "
                                             r"--torque-limit joint1=VALUE,joint2=VALUE "):
        load_robot(path)
    r = load_robot(path, effort_limit=[5.0, 3.0, 1.0])
    np.testing.assert_allclose(r.effort_limit, [5.0, 3.0, 1.0])
    with pytest.raises(ConfigError, match="must be finite and > 0"):
        load_robot(path, effort_limit=[5.0, np.inf, 1.0])


@pytest.mark.parametrize("effort, shown", [("nan", "nan N·m"), ("inf", "inf N·m"),
                                           ("-5", "-5 N·m"), ("1e30", "1e+30 N·m")])
def test_unusable_effort_named_as_written(write_urdf, effort, shown):
    # nan/inf were reported as "missing"; -5 gave Pinocchio's "min_effort > max_effort".
    path = write_urdf(three_link_urdf().replace('effort="40"', f'effort="{effort}"', 1))
    with pytest.raises(RobotLoadError, match=f"usable effort limit: joint1 = {re.escape(shown)}; "):
        load_robot(path)
    assert load_robot(path, effort_limit=[1, 2, 3]).effort_limit[0] == 1


def test_zero_range_joint_refused(write_urdf):
    # lower = upper: the joint cannot move and the home trajectory has no room (the skew check
    # used to report 3.6e+285). example-robot-data's double pendulum has lower = upper = 0.
    text = three_link_urdf().replace('lower="-2.5" upper="2.5"', 'lower="1" upper="1"', 1)
    with pytest.raises(RobotLoadError, match=r"position range is empty \(lower = upper\): "
                                             r"joint1 \(1 … 1\); .*type=\"fixed\""):
        load_robot(write_urdf(text), check=False)
    with pytest.raises(RobotLoadError, match=r"joint1 \(0 … 0\), joint2 \(0 … 0\)"):
        load_robot("double_pendulum", effort_limit=[5.0, 3.0])


def test_continuous_joint_is_an_unbounded_revolute(write_urdf):
    revolute = load_robot(write_urdf(three_link_urdf(), "rev.urdf"))
    text = three_link_urdf(kind="continuous")
    with pytest.raises(RobotLoadError, match=r"joint1 \(missing\)"):    # no <limit>: no effort
        load_robot(write_urdf(text, "cont.urdf"))
    cont = load_robot(write_urdf(text, "cont.urdf"), effort_limit=[40, 40, 40])
    assert cont.nq == cont.nv == 3
    assert cont.position_limits[1][0] > 1e100
    rng = np.random.default_rng(1)
    for _ in range(5):
        q, v, a = rng.normal(size=(3, 3))
        np.testing.assert_allclose(cont.inverse_dynamics(q, v, a),
                                   revolute.inverse_dynamics(q, v, a), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace("</robot>", "</robt>"), r"XML error"),
    (lambda t: t.replace('<parent link="link1"/>', '<parent link="link9"/>'),
     r"joint 'joint2': parent link 'link9' does not exist"),
    (lambda t: t.replace('lower="-2.5" ', "", 1), r"joint 'joint1': <limit> has no lower"),
])
def test_malformed_urdf_one_clear_line(write_urdf, capfd, edit, message):
    path = write_urdf(edit(three_link_urdf()))
    with pytest.raises(RobotLoadError, match=message) as info:
        load_robot(path)
    text = str(info.value)
    assert text.startswith(str(path)) and "\n" not in text
    assert capfd.readouterr().err == ""                     # no urdfdom noise on stderr


def test_package_uri_resolved(tmp_path):
    pkg = tmp_path / "my_arm"
    (pkg / "urdf").mkdir(parents=True)
    (pkg / "meshes").mkdir()
    (pkg / "meshes" / "link1.stl").write_text("solid x\nendsolid x\n")
    text = three_link_urdf(visual='\n    <visual><geometry><mesh filename="package://my_arm/'
                                  'meshes/link1.stl"/></geometry></visual>')
    (pkg / "urdf" / "arm.urdf").write_text(text)
    r = load_robot(pkg / "urdf" / "arm.urdf")
    assert r.nv == 3 and tmp_path in r.package_dirs


def test_integrity_errors_name_link_and_property(write_urdf):
    with pytest.raises(RobotLoadError, match=r"link 'link2'.*mass 0 kg must be > 0"):
        load_robot(write_urdf(three_link_urdf(masses=(2.0, 0.0, 1.0), inertia=(0, 0, 0))))
    with pytest.raises(RobotLoadError, match=r"link 'link2'.*triangle inequality"):
        load_robot(write_urdf(three_link_urdf(inertia=(0.001, 0.001, 0.05))))
    with pytest.raises(RobotLoadError, match=r"link 'link2'.*not positive definite"):
        load_robot(write_urdf(three_link_urdf(inertia=(-0.01, 0.02, 0.02))))


def test_unknown_name_and_lock():
    with pytest.raises(RobotLoadError, match=r"unknown robot 'nope'.*two_link.*ur5"):
        load_robot("nope")
    with pytest.raises(RobotLoadError, match=r"cannot lock \['hand'\]"):
        load_robot("ur5", lock_joints=("hand",))


def test_available_robots_lists_arms_not_floating_bases():
    names = {e.name for e in available_robots()}
    assert {"two_link", "ur5", "panda", "ur3"} <= names
    assert "solo12" not in names and "anymal" not in names
