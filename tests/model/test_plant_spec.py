"""The plant description is checked before anything runs: each bad value is named."""

import pytest

from oft_control.errors import ConfigError, RobotLoadError
from oft_control.experiments.run_spec import RunSpec, build_run
from oft_control.model.plant_spec import PlantSpec

from urdf_samples import three_link_urdf, write_urdf  # noqa: F401  (write_urdf is a fixture)


@pytest.mark.parametrize("kwargs, words", [
    (dict(engine="bullet"), "plant engine 'bullet'; valid: ['pinocchio', 'mujoco']"),
    (dict(armature=(0.1, -0.2)), "plant armature = [0.1, -0.2] must be finite and ≥ 0"),
    (dict(actuator_time_constant=(0.0, 0.01)), "plant actuator_time_constant = [0.0, 0.01]"),
    (dict(friction="cicese_two_link", friction_terms="viscous"), "not both"),
    (dict(friction_coefficients={"viscous": [1, 1]}), "need friction_terms"),
])
def test_bad_plant_values_are_named(kwargs, words):
    with pytest.raises(ConfigError, match=words.replace("[", r"\[").replace("]", r"\]")
                       .replace("(", r"\(").replace(")", r"\)")):
        PlantSpec(**kwargs)


@pytest.mark.parametrize("plant, words", [
    (PlantSpec(friction="tarmac"), "unknown friction preset 'tarmac'"),
    (PlantSpec(friction="panda_sigmoid"), "plant friction has 7 joints; two_link has 2"),
    (PlantSpec(friction_terms="viscous+coulomb",
               friction_coefficients={"viscous": [1.0, 2.0, 3.0], "coulomb": [1.0, 1.0]}),
     "3"),
    (PlantSpec(friction_terms="viscous", friction_coefficients={"viscous": [-1.0, 1.0]}),
     "viscous"),
    (PlantSpec(friction_terms="viscous", friction_coefficients={"visc": [1.0, 1.0]}),
     "plant friction coefficient 'visc' is unknown"),
    (PlantSpec(armature=(0.1, 0.1, 0.1)), "plant armature .* needs 2 values"),
])
def test_bad_plant_descriptions_are_refused_before_the_run(plant, words):
    """build_run refuses them (nothing is simulated) with a message naming the value."""
    with pytest.raises(ConfigError, match=words):
        build_run(RunSpec(duration=0.01, plant=plant))


def test_a_plant_urdf_with_other_joints_is_refused(write_urdf):
    """A plant URDF whose joint names differ from the model's is named with both lists."""
    path = write_urdf(three_link_urdf())
    with pytest.raises((ConfigError, RobotLoadError), match="joints"):
        build_run(RunSpec(duration=0.01, plant=PlantSpec(urdf=str(path))))


def test_mujoco_refuses_what_it_cannot_represent():
    """MuJoCo has viscous damping and Coulomb frictionloss, no Stribeck/sigmoid and no lag:
    the run builder refuses the lag before anything is simulated."""
    from oft_control.simulation import SensorModel
    sampled = SensorModel(sample_rate_hz=1000.0)
    with pytest.raises(ConfigError, match="no actuator lag"):
        build_run(RunSpec(duration=0.01, sensor=sampled,
                          plant=PlantSpec(engine="mujoco", actuator_time_constant=(0.01,))))


def test_a_plant_urdf_with_the_locked_joint_welded_takes_the_models_other_locks(tmp_path):
    """The model locks joint2 (a one-joint arm); a plant URDF in which joint2 is already a
    fixed joint (as `oft identify` writes it) is built without trying to lock it again, and
    has the model's one joint."""
    from oft_control.model.catalog import URDF_DIR, load_robot
    from oft_control.simulation.plant import build_plant

    text = (URDF_DIR / "two_link.urdf").read_text()
    start = text.index('<joint name="joint2"')
    head, rest = text[:start], text[start:]
    rest = rest.replace('type="revolute"', 'type="fixed"', 1)
    welded = tmp_path / "welded.urdf"
    welded.write_text(head + rest)
    robot = load_robot("two_link", lock_joints={"joint2": 0.0})
    plant = build_plant(PlantSpec(urdf=str(welded)), robot)
    assert plant.robot.joint_names == robot.joint_names == ["joint1"]


@pytest.mark.parametrize("flag, name", [("--viscous", "viscous"), ("--coulomb", "coulomb")])
@pytest.mark.parametrize("command", ["run", "tune"])
def test_one_friction_value_on_the_command_line_serves_every_joint(command, flag, name):
    """`--viscous 0.05` (one value, parsed as a one-element list) gives every joint of the
    two-link arm 0.05, exactly as the TOML scalar `[plant] viscous = 0.05` does; two values
    stay per joint, and three on a 2-joint arm are still refused."""
    import numpy as np

    from oft_control.cli import build_parser
    from oft_control.cli.args import plant_spec_from_args
    from oft_control.model.catalog import load_robot
    from oft_control.model.plant_spec import plant_friction

    robot = load_robot("two_link")
    other = "--coulomb" if name == "viscous" else "--viscous"
    tail = ["two_link"] if command == "tune" else []
    args = build_parser().parse_args([command, *tail, "--friction-model", "viscous+coulomb",
                                      flag, "0.05", other, "0.3,0.2"])
    from_cli = plant_friction(plant_spec_from_args(args), robot)
    np.testing.assert_array_equal(getattr(from_cli, name), [0.05, 0.05])
    toml_like = PlantSpec(friction_terms="viscous+coulomb", friction_coefficients={
        name: 0.05, ("coulomb" if name == "viscous" else "viscous"): [0.3, 0.2]})
    from_toml = plant_friction(toml_like, robot)
    np.testing.assert_array_equal(from_cli.viscous, from_toml.viscous)
    np.testing.assert_array_equal(from_cli.coulomb, from_toml.coulomb)
    with pytest.raises(ConfigError, match="needs one value per joint"):
        plant_friction(PlantSpec(friction_terms="viscous+coulomb", friction_coefficients={
            "viscous": [0.1, 0.1, 0.1], "coulomb": [0.3]}), robot)
