"""The files `oft identify` hands on: the identified URDF loads back to the same parameters,
the [plant] table builds a plant, the θ̂(0) file drives `build_run` and is refused for
another robot."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from oft_control.errors import ConfigError
from oft_control.experiments.run_spec import RunSpec, build_run
from oft_control.identification.outputs import (identified_urdf_text, plant_table,
                                                run_options, write_identified_urdf,
                                                write_theta0_file)
from oft_control.model.catalog import load_robot

from .conftest import FRICTION


def _scaled(robot, factor: float) -> np.ndarray:
    """π with every body scaled by `factor` (mass, m·c and inertia: still physical)."""
    return robot.standard_parameters() * factor


def test_two_link_urdf_round_trip(tmp_path):
    """load_robot(identified.urdf) has the written π to 1e-9."""
    robot = load_robot("two_link")
    pi = _scaled(robot, 1.1)
    path = write_identified_urdf(tmp_path / "id.urdf", robot, pi)
    back = load_robot(str(path))
    assert back.joint_names == robot.joint_names
    np.testing.assert_allclose(back.standard_parameters(), pi, atol=1e-9)
    with pytest.raises(ConfigError, match="exists"):
        write_identified_urdf(path, robot, pi)


def test_urdf_joint_without_child_link_is_a_config_error(tmp_path):
    """A joint of the robot's file that lost its <child link> (file edited after loading):
    a ConfigError naming the file, the joint and the element, not an AttributeError."""
    path = tmp_path / "arm.urdf"
    text = load_robot("two_link").urdf_path.read_text()
    path.write_text(text)
    robot = load_robot(str(path))
    assert text.count('<child link="link1"/>') == 1
    path.write_text(text.replace('<child link="link1"/>', ""))
    with pytest.raises(ConfigError, match=r"arm\.urdf: URDF joint 'joint1' has no <child link"):
        identified_urdf_text(robot, robot.standard_parameters())


def test_panda_urdf_round_trip_with_welded_and_locked_links(tmp_path):
    """Panda: link 8, the hand and the (locked) fingers are welded to joint 7's body; the
    written file loads from another folder (absolute mesh paths) with the 7 arm joints and
    the written π to 1e-9."""
    robot = load_robot("panda")
    pi = robot.standard_parameters().copy()
    pi[-10:] *= 1.3                                   # a heavier last body (payload)
    path = write_identified_urdf(tmp_path / "panda_id.urdf", robot, pi)
    back = load_robot(str(path))
    assert back.joint_names == robot.joint_names
    np.testing.assert_allclose(back.standard_parameters(), pi, atol=1e-9)


def test_plant_table_is_a_plant(tmp_path):
    """The [plant] TOML of identified friction and armature is read by experiment files'
    PlantSection and builds a plant with that friction and armature."""
    from oft_control.experiments.spec import PlantSection
    from oft_control.simulation.plant import build_plant

    robot = load_robot("two_link")
    text = plant_table(None, FRICTION, [0.0, 0.2])
    table = tomllib.loads(text)["plant"]
    plant = build_plant(PlantSection(**table).plant_spec(n=2), robot)
    np.testing.assert_allclose(plant.robot.model.armature, [0.0, 0.2])
    np.testing.assert_allclose(plant.friction.torque(np.array([0.5, -0.5])),
                               FRICTION.torque(np.array([0.5, -0.5])))
    assert run_options("x.urdf", FRICTION, [0.0, 0.2]) == (
        "--plant-urdf x.urdf --friction-model viscous+coulomb --viscous 2,0.3 --coulomb 3,1 "
        "--coulomb-smoothing 0.01 --armature 0,0.2")


def test_theta0_file_drives_build_run(tmp_path):
    """θ̂(0) from the file is the controller's initial estimate: the five closed-form θ of
    the identified (here 1.1 ×) two-link arm; the Panda's file is refused for two_link."""
    robot = load_robot("two_link")
    identified = robot.with_parameters(_scaled(robot, 1.1))
    path = write_theta0_file(tmp_path / "theta0.json", robot, identified)
    doc = json.loads(path.read_text())
    built = build_run(RunSpec(theta0_file=str(path), duration=1.0))
    np.testing.assert_allclose(built.setup.theta_model, doc["theta"])
    np.testing.assert_allclose(doc["theta"], 1.1 * built.regressor.true_parameters(robot))
    panda = load_robot("panda")
    other = write_theta0_file(tmp_path / "panda.json", panda, panda)
    with pytest.raises(ConfigError, match="the file has 43 parameters.*two_link has 5"):
        build_run(RunSpec(theta0_file=str(other), duration=1.0))


def test_experiment_files_take_a_theta0_file(tmp_path):
    """``[simulation] theta0_file`` (relative to the experiment file) sets θ̂(0) of the
    controllers without a model_scale; one with model_scale keeps scale · θ_nominal."""
    from oft_control.experiments.build import build_experiment_run
    from oft_control.experiments.spec import expand_runs, load_experiment

    robot = load_robot("two_link")
    identified = robot.with_parameters(_scaled(robot, 1.1))
    doc = json.loads(write_theta0_file(tmp_path / "theta0.json", robot, identified).read_text())
    (tmp_path / "e.toml").write_text(
        '[experiment]\nname = "t0"\n[simulation]\nduration = 0.5\ntheta0_file = "theta0.json"\n'
        '[[controllers]]\nname = "adaptive_oft"\n'
        '[[controllers]]\nname = "adaptive_oft"\nlabel = "scaled"\nmodel_scale = 0.5\n')
    spec = load_experiment(tmp_path / "e.toml")
    from_file, scaled = (build_experiment_run(r, spec.source) for r in expand_runs(spec))
    np.testing.assert_allclose(from_file.controller.theta_initial, doc["theta"])
    np.testing.assert_allclose(scaled.controller.theta_initial,
                               0.5 * scaled.regressor.true_parameters(robot))


def test_theta0_file_carries_the_identified_friction_for_adapt_friction(tmp_path, caplog):
    """With friction and armature, θ̂(0) is the closed-form θ then f_v, f_c, J_m of the
    friction columns (named ``<joint>.<column>``); `oft run --adapt-friction` starts its
    friction columns from them: θ̂(0) of viscous+coulomb+rotor_inertia is (θ, 2, 0.3, 3, 1,
    0, 0.2). Without --adapt-friction they are unused (said in the log); an ε other than the
    controller's is warned about."""
    import logging

    from oft_control.identification.outputs import adapt_friction_options
    from oft_control.model.friction import JointFriction

    robot = load_robot("two_link")
    identified = robot.with_parameters(_scaled(robot, 1.1))
    path = write_theta0_file(tmp_path / "theta0.json", robot, identified, friction=FRICTION,
                             armature=[0.0, 0.2])
    doc = json.loads(path.read_text())
    assert doc["parameter_names"][5:] == [
        "joint1.viscous", "joint2.viscous", "joint1.coulomb", "joint2.coulomb",
        "joint1.rotor_inertia", "joint2.rotor_inertia"]
    assert doc["coulomb_smoothing"] == 0.01
    assert adapt_friction_options(doc) == "--adapt-friction viscous+coulomb+rotor_inertia"
    built = build_run(RunSpec(theta0_file=str(path), duration=1.0,
                              adapt_friction="viscous+coulomb+rotor_inertia"))
    np.testing.assert_allclose(built.setup.theta_model[:5], doc["theta"][:5])
    np.testing.assert_allclose(built.setup.theta_model[5:], [2.0, 0.3, 3.0, 1.0, 0.0, 0.2])
    coulomb_only = build_run(RunSpec(theta0_file=str(path), duration=1.0,
                                     adapt_friction="coulomb"))
    np.testing.assert_allclose(coulomb_only.setup.theta_model[5:], [3.0, 1.0])
    with caplog.at_level(logging.WARNING, logger="oft_control.experiments.run_spec"):
        plain = build_run(RunSpec(theta0_file=str(path), duration=1.0))
    assert plain.setup.theta_model.shape == (5,)
    assert ("its 6 friction entries are not used: they start the friction columns of "
            "--adapt-friction (e.g. viscous+coulomb+rotor_inertia)") in caplog.text
    wide = JointFriction("viscous+coulomb", viscous=(2.0, 0.3), coulomb=(3.0, 1.0),
                         smoothing=0.05)
    other = write_theta0_file(tmp_path / "eps.json", robot, identified, friction=wide)
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="oft_control.experiments.run_spec"):
        build_run(RunSpec(theta0_file=str(other), duration=1.0, adapt_friction="coulomb"))
    assert "ε = 0.05 rad/s, the controller's Coulomb columns use ε = 0.01 rad/s" in caplog.text


def test_experiment_with_adapt_friction_starts_from_the_files_friction(tmp_path):
    """An experiment's ``[[controllers]] adapt_friction`` with ``[simulation] theta0_file``
    starts θ̂_f(0) at the file's friction (not at 0, as it does without a file)."""
    from oft_control.experiments.build import build_experiment_run
    from oft_control.experiments.spec import expand_runs, load_experiment

    robot = load_robot("two_link")
    write_theta0_file(tmp_path / "theta0.json", robot, robot, friction=FRICTION)
    (tmp_path / "e.toml").write_text(
        '[experiment]\nname = "t0f"\n[simulation]\nduration = 0.5\ntheta0_file = "theta0.json"\n'
        '[[controllers]]\nname = "adaptive_oft"\nadapt_friction = "viscous+coulomb"\n')
    spec = load_experiment(tmp_path / "e.toml")
    (run,) = (build_experiment_run(r, spec.source) for r in expand_runs(spec))
    np.testing.assert_allclose(run.controller.theta_initial[5:], [2.0, 0.3, 3.0, 1.0])


@pytest.mark.parametrize("names, theta, match", [
    (["joint9.viscous"], [1.0], r"entry 'joint9.viscous' after the regressor's 5 parameters "
                                r"is not a friction column of two_link"),
    (["joint1.stiction"], [1.0], "is not a friction column"),
    (["joint1.viscous"], [-1.0], r"joint1.viscous = -1 must be ≥ 0"),
    (["joint1.viscous", "joint1.viscous"], [1.0, 2.0], "entry 'joint1.viscous' is named twice"),
    (["joint1.viscous"], [], "theta has 5 values and parameter_names 6 names"),
    (["joint1.viscous"], ["x"], r"theta\[5\] \(joint1.viscous\) = 'x' is not a finite number"),
    (["joint1.viscous"], ["1.5"], r"theta\[5\] \(joint1.viscous\) = '1.5' is not a finite"),
    (["joint1.viscous"], [True], r"theta\[5\] \(joint1.viscous\) = True is not a finite"),
    (["joint1.viscous"], [10 ** 400], r"theta\[5\] \(joint1.viscous\) = 1000.* is not a fin"),
])
def test_bad_friction_entries_of_a_theta0_file_are_refused(tmp_path, names, theta, match):
    """Entries after the regressor's must be ``<joint>.<column>`` of this robot, ≥ 0, once."""
    robot = load_robot("two_link")
    doc = json.loads(write_theta0_file(tmp_path / "t.json", robot, robot).read_text())
    doc["parameter_names"] += names
    doc["theta"] = doc["theta"][:5] + theta
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(ConfigError, match=match):
        build_run(RunSpec(theta0_file=str(bad), duration=1.0))


@pytest.mark.parametrize("eps", [0, -1.0, True, "0.01", 10 ** 400, [0.01]])
def test_a_bad_coulomb_smoothing_of_a_theta0_file_is_refused(tmp_path, eps):
    """ε of the file's Coulomb entries: a number > 0, refused by name otherwise."""
    robot = load_robot("two_link")
    doc = json.loads(write_theta0_file(tmp_path / "t.json", robot, robot,
                                       friction=FRICTION).read_text())
    doc["coulomb_smoothing"] = eps
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(ConfigError, match="coulomb_smoothing = .* must be a number > 0"):
        build_run(RunSpec(theta0_file=str(bad), duration=1.0, adapt_friction="coulomb"))


def test_an_arm_whose_regressor_has_armature_columns_gets_the_identified_armature():
    """talos_arm's model carries armature (0.1 on six joints), so its controller regressor has
    armature columns of its own: θ̂(0) holds the identified J_m (0.5 here) in them, not the
    catalogue's, and no rotor_inertia entries; without an identified J_m, the fit's 0."""
    from oft_control.experiments.run_spec import controller_regressor
    from oft_control.identification.outputs import theta0_document

    talos = load_robot("talos_arm")
    regressor = controller_regressor(talos)
    assert regressor.include_armature
    doc = theta0_document(talos, talos, armature=[0.5] * talos.nv)
    assert not any(n.endswith(".rotor_inertia") for n in doc["parameter_names"])
    heavy = talos.copy()
    heavy.model.armature[:] = 0.5
    np.testing.assert_allclose(doc["theta"], regressor.true_parameters(heavy), atol=1e-12)
    assert not np.allclose(doc["theta"], regressor.true_parameters(talos))
    bare = talos.copy()
    bare.model.armature[:] = 0.0
    np.testing.assert_allclose(theta0_document(talos, talos)["theta"],
                               regressor.true_parameters(bare), atol=1e-12)
