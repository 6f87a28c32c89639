"""Robot packages as ROS users have them: --package-dir, colcon's symlinked installs, missing
meshes as warnings, locked joints (a gripper), torque limits by joint name, and `oft check`'s
base-parameter row on a model whose dependent columns are only nearly dependent."""

from __future__ import annotations

import argparse
import logging
import os

import numpy as np
import pytest

from oft_control.cli import main
from oft_control.cli.args import lock_joint, torque_limits
from oft_control.errors import ConfigError, RobotLoadError
from oft_control.model.catalog import load_robot

from urdf_samples import three_link_urdf

STL = "solid x\nendsolid x\n"
MESH = ('\n    <visual><geometry><mesh filename="package://my_arm/meshes/link1.stl"/>'
        '</geometry></visual>')
PACKAGE_XML = '<?xml version="1.0"?><package format="3"><name>my_arm</name></package>\n'


def colcon_workspace(root):
    """src/my_arm (package.xml, urdf, meshes) and install/my_arm/share/my_arm whose files are
    symbolic links into src, as ``colcon build --symlink-install`` makes them."""
    src = root / "src" / "my_arm"
    for sub in ("urdf", "meshes"):
        (src / sub).mkdir(parents=True)
    (src / "package.xml").write_text(PACKAGE_XML)
    (src / "meshes" / "link1.stl").write_text(STL)
    (src / "urdf" / "arm.urdf").write_text(three_link_urdf(visual=MESH))
    share = root / "install" / "my_arm" / "share"
    for rel in ("package.xml", "meshes/link1.stl", "urdf/arm.urdf"):
        (share / "my_arm" / rel).parent.mkdir(parents=True, exist_ok=True)
        os.symlink(src / rel, share / "my_arm" / rel)
    copy = root / "elsewhere" / "arm.urdf"           # e.g. a URDF written by xacro
    copy.parent.mkdir()
    copy.write_text(three_link_urdf(visual=MESH))
    return src, share, copy


def test_colcon_symlinked_package_loads_with_package_dir(tmp_path):
    # The mesh under install/…/share/my_arm is a link to src/my_arm: it resolves outside the
    # installed package folder but inside a package whose package.xml names my_arm.
    src, share, copy = colcon_workspace(tmp_path)
    robot = load_robot(copy, package_dirs=(share,))
    assert robot.nv == 3 and share in robot.package_dirs
    from oft_control.results.provenance import referenced_files
    assert referenced_files(copy, (share,)) == [(src / "meshes" / "link1.stl").resolve()]


def test_symlink_to_a_file_outside_every_package_is_refused(tmp_path):
    # A link inside the package to a file outside any declared folder or named package.
    src, share, copy = colcon_workspace(tmp_path)
    (src / "package.xml").unlink()                  # src/my_arm is no longer a package
    secret = tmp_path / "secret.stl"
    secret.write_text(STL)
    (share / "my_arm" / "meshes" / "link1.stl").unlink()
    os.symlink(secret, share / "my_arm" / "meshes" / "link1.stl")
    with pytest.raises(RobotLoadError, match="points outside its package folder"):
        load_robot(copy, package_dirs=(share,))
    # Declaring the folder the link points into accepts it (the user vouches for it), for
    # loading and for the digest of the robot's files that a result records.
    assert load_robot(copy, package_dirs=(share, tmp_path)).nv == 3
    from oft_control.results.provenance import referenced_files
    assert referenced_files(copy, (share, tmp_path)) == [secret.resolve()]


def test_missing_visual_mesh_is_a_warning_and_drawn_as_a_sphere(tmp_path, caplog):
    copy = tmp_path / "arm.urdf"
    copy.write_text(three_link_urdf(visual=MESH))
    with caplog.at_level(logging.WARNING, logger="oft_control.model.urdf"):
        robot = load_robot(copy)                      # no package folder: mesh not found
    text = caplog.text
    assert "link 'link1': visual mesh 'package://my_arm/meshes/link1.stl'" in text
    assert "--package-dir" in text and "placeholder" in text
    import coal

    from oft_control.viz.animation.geometry import visual_models
    visual, _ = visual_models(robot)
    shapes = [g.geometry for g in visual.geometryObjects]
    assert len(shapes) == 1 and isinstance(shapes[0], coal.Sphere)
    assert shapes[0].radius == pytest.approx(0.03)


def test_package_dir_that_is_not_a_folder(tmp_path, capsys):
    copy = tmp_path / "arm.urdf"
    copy.write_text(three_link_urdf())
    assert main(["check", str(copy), "--package-dir", str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err
    assert f"package folder {str(tmp_path / 'nope')!r} (--package-dir) does not exist" in err


GRIPPER = """
  <joint name="gripper" type="prismatic">
    <parent link="link3"/> <child link="finger"/>
    <origin xyz="0.4 0 0"/> <axis xyz="1 0 0"/>
    <limit lower="0" upper="0.04" effort="20" velocity="0.1"/>
  </joint>
  <link name="finger">
    <inertial><origin xyz="0.03 0.01 0"/><mass value="0.3"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
  </link>
</robot>"""


def gripper_urdf(tmp_path):
    path = tmp_path / "gripper_arm.urdf"
    path.write_text(three_link_urdf().replace("</robot>", GRIPPER))
    return path


def test_locked_gripper_is_payload_at_its_value(tmp_path):
    # Independent truth: RNEA of the full 4-joint model with the gripper held at 0.02 m
    # (zero velocity and acceleration) gives the arm joints' torques of the reduced model.
    path = gripper_urdf(tmp_path)
    full = load_robot(path)
    locked = load_robot(path, lock_joints={"gripper": 0.02})
    assert locked.joint_names == ["joint1", "joint2", "joint3"]
    assert locked.locked_joints == {"gripper": 0.02}
    rng = np.random.default_rng(3)
    for _ in range(4):
        q, v, a = rng.uniform(-1, 1, size=(3, 3))
        tau_full = full.inverse_dynamics(np.r_[q, 0.02], np.r_[v, 0], np.r_[a, 0])
        np.testing.assert_allclose(locked.inverse_dynamics(q, v, a), tau_full[:3],
                                   rtol=1e-12, atol=1e-12)
    with pytest.raises(ConfigError, match=r"lock value 0.1 of joint 'gripper' \(--lock-joint "
                                          r"gripper=VALUE\) is outside its position limits "
                                          r"\[0, 0.04\]"):
        load_robot(path, lock_joints={"gripper": 0.1})


def test_lock_joint_on_the_command_line_and_in_an_experiment(tmp_path, capsys):
    path = gripper_urdf(tmp_path)
    out = tmp_path / "run"
    assert main(["run", "--robot", str(path), "--lock-joint", "gripper=0.01", "--duration",
                 "0.05", "--no-plots", "--out", str(out)]) == 0
    from oft_control.results.storage import load_result
    result = load_result(out)
    assert result.joint_names == ["joint1", "joint2", "joint3"]
    assert result.config["robot"]["locked_joints"] == {"gripper": 0.01}
    assert result.config["run_spec"]["lock_joints"] == {"gripper": 0.01}
    from oft_control.viz.animation.frames import resolve_robot
    assert resolve_robot(result).locked_joints == {"gripper": 0.01}   # drawn as it ran
    # The same in an experiment file: [robot] lock_joints and package_dirs (relative to it).
    (tmp_path / "pkgs").mkdir()
    file = tmp_path / "exp.toml"
    file.write_text(f'[robot]\nname = "{path.name}"\nlock_joints = {{gripper = 0.01}}\n'
                    f'package_dirs = ["pkgs"]\n[simulation]\nduration = 0.05\n'
                    f'[[controllers]]\nname = "adaptive_oft"\n')
    from oft_control.experiments.build import build_experiment_run
    from oft_control.experiments.spec import expand_runs, load_experiment
    spec = load_experiment(file)
    assert spec.robot.package_dirs == (str((tmp_path / "pkgs").resolve()),)
    built = build_experiment_run(expand_runs(spec)[0], str(file))
    assert built.nominal.joint_names == ["joint1", "joint2", "joint3"]
    assert built.nominal.locked_joints == {"gripper": 0.01}


def test_torque_limits_by_joint_name(tmp_path):
    # joint2 has no effort limit: name it alone; naming joint1 too overrides its 40 N·m.
    path = tmp_path / "arm.urdf"
    path.write_text(three_link_urdf().replace('effort="40" ', "", 2).replace(
        '<limit lower="-2.5"', '<limit effort="40" lower="-2.5"', 1))
    with pytest.raises(RobotLoadError, match=r"joint2 \(missing\)"):
        load_robot(path)
    np.testing.assert_array_equal(load_robot(path, effort_limit={"joint2": 7}).effort_limit,
                                  [40, 7, 40])
    np.testing.assert_array_equal(
        load_robot(path, effort_limit={"joint1": 5, "joint2": 7}).effort_limit, [5, 7, 40])
    with pytest.raises(ConfigError, match=r"for \['elbow'\]: no such moving joint; joints are "
                                          r"\['joint1', 'joint2', 'joint3'\]"):
        load_robot(path, effort_limit={"elbow": 7})
    with pytest.raises(ConfigError, match=r"still without a usable effort limit: joint2 "
                                          r"\(missing\); add them \(--torque-limit "
                                          r"joint1=5,joint2=VALUE\)"):
        load_robot(path, effort_limit={"joint1": 5})


def test_torque_limit_argument_forms():
    assert torque_limits("150,15") == (150.0, 15.0)
    assert torque_limits("wrist=5,gripper=2.5") == {"wrist": 5.0, "gripper": 2.5}
    for bad in ("wrist=0", "wrist=-1", "wrist=x", "=5", "wrist=5,wrist=6", "wrist=5,7"):
        with pytest.raises(argparse.ArgumentTypeError):
            torque_limits(bad)
    assert lock_joint("gripper=0.02") == ("gripper", 0.02)
    for bad in ("gripper", "gripper=inf", "=1"):
        with pytest.raises(argparse.ArgumentTypeError):
            lock_joint(bad)


def test_nearly_dependent_columns_warn_and_real_errors_still_fail(monkeypatch):
    # bravo7_no_ee writes π/2 as 1.57: columns dropped as dependent have |R_rr| = 1.3e-10
    # |R_00|, so Y_base θ_base differs from RNEA by 6.1e-11 relative (above the rounding
    # threshold 3.6e-11, below the truncation bound): a warning, the report passes.
    from oft_control.diagnostics import check_robot
    from oft_control.regressor.base_parameters import BaseParameterRegressor

    robot = load_robot("bravo7_no_ee", effort_limit={"joint1": 10, "joint4": 10, "joint6": 10},
                       check=False)
    report = check_robot(robot, samples=4)
    row = {r.name: r for r in report.rows}["Y_base·θ_base vs RNEA"]
    assert row.status == "warn" and report.passed, report.format()
    assert "nearly, not exactly dependent" in row.detail
    # A θ_base wrong by 1e-7 relative is far beyond both bounds: FAIL.
    true_parameters = BaseParameterRegressor.true_parameters
    monkeypatch.setattr(BaseParameterRegressor, "true_parameters",
                        lambda self, r: true_parameters(self, r) * (1 + 1e-7))
    report = check_robot(robot, samples=4)
    assert {r.name: r for r in report.rows}["Y_base·θ_base vs RNEA"].status == "FAIL"


def test_the_example_workspace_loads_and_draws(tmp_path):
    # examples/ros_ws: a URDF outside its package (hand mesh package://my_arm_description/…,
    # a 12-triangle box) with a finger joint that has no effort limit, as in the README.
    from pathlib import Path

    from oft_control.viz.animation.geometry import visual_models

    root = Path(__file__).resolve().parents[2] / "examples" / "ros_ws"
    robot = load_robot(root / "my_arm_gripper.urdf", package_dirs=(root / "src",),
                       lock_joints={"finger": 0.01})
    assert robot.joint_names == ["shoulder", "elbow", "wrist"]
    visual, _ = visual_models(robot)          # urdfdom itself would refuse the missing effort
    hand = [g.geometry for g in visual.geometryObjects if g.name.startswith("hand")]
    assert len(hand) == 1 and hand[0].num_tris == 12


@pytest.mark.parametrize("table, words", [
    ('torque_limit = {joint2 = 7.0}', None),
    ('torque_limit = {joint2 = "7"}', "robot.torque_limit: expected a table of numbers"),
    ('lock_joints = ["finger"]', "robot.lock_joints: expected a table of numbers"),
    ('package_dirs = "pkgs"', "robot.package_dirs: expected a list of strings"),
])
def test_robot_section_keys_are_checked(table, words):
    from oft_control.experiments.spec import parse_experiment
    import tomllib

    data = tomllib.loads(f'[robot]\nname = "two_link"\n{table}\n'
                         f'[[controllers]]\nname = "adaptive_oft"\n')
    if words is None:
        assert parse_experiment(data, "x.toml").robot.torque_limit == {"joint2": 7.0}
    else:
        with pytest.raises(ConfigError, match=words):
            parse_experiment(data, "x.toml")


def test_a_urdf_copied_out_of_example_robot_data_finds_its_meshes(tmp_path, caplog):
    # ur5_robot.urdf refers to package://example-robot-data/robots/ur_description/meshes/…;
    # copied elsewhere it warns without the package folder and finds all 14 with it.
    import shutil

    from oft_control.model.catalog import _erd_source
    from oft_control.results.provenance import referenced_files

    source = _erd_source("ur5")
    copy = tmp_path / "ur5_copy.urdf"
    shutil.copy(source.urdf, copy)
    with caplog.at_level(logging.WARNING, logger="oft_control.model.urdf"):
        load_robot(copy)
    assert "(and 11 more) not found" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="oft_control.model.urdf"):
        robot = load_robot(copy, package_dirs=(source.package_dir,))
    assert caplog.text == "" and robot.nv == 6
    assert len(referenced_files(copy, (source.package_dir,))) == 14
