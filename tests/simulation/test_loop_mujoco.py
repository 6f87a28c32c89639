"""MuJoCo plant (`oft_control.mujoco_plant`, `oft_control.mujoco_loop`) against independent
truths: Pinocchio's RNEA, closed forms of viscous and Coulomb friction, the Pinocchio closed loop.

Plant theory: docs/theory.md §7.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from oft_control.controllers import (ComputedTorqueGains, ComputedTorqueOracle,
                                     PDFiniteDifference, PDGains, two_link_preset)
from oft_control.errors import ConfigError, RobotLoadError
from oft_control.simulation.loop_mujoco import simulate_mujoco
from oft_control.simulation.mujoco_plant import MujocoPlant
from oft_control.model.robot import Robot
from oft_control.model.catalog import load_robot, load_urdf
from oft_control.experiments.run_spec import RunSpec, build_run
from oft_control.simulation.sensor import SensorModel
from oft_control.simulation import SimulationOptions, simulate
from oft_control.trajectory import paper_trajectory

RNEA_TOL = 1e-12
"""|mj_inverse − pin.rnea|, N·m (measured ≤ 9e-14 on two_link, UR5 and Panda)."""
TWO_ENGINE_TOL = 1e-12
"""max |q_pinocchio − q_mujoco|, rad, of the frictionless sampled loops (measured ≈ 1.2e-15
on two_link over 20 s, ≈ 1.6e-15 on UR5 over 5 s, ≈ 2.4e-15 on Panda over 3 s)."""

LINK = ('<link name="{name}"><inertial><origin xyz="{cx} 0 0"/><mass value="{mass}"/>'
        '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="{izz}"/></inertial></link>')
JOINT = ('<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
         '<origin xyz="0.1 {y} 0"/><axis xyz="0 0 1"/>'
         '<limit lower="-3" upper="3" effort="10" velocity="3"/></joint>')


def with_armature(robot: Robot, armature: np.ndarray) -> Robot:
    """A copy of `robot` whose Pinocchio model has rotor inertia `armature` (kg·m²)."""
    model = robot.model.copy()
    model.armature = np.asarray(armature, float)
    return robot._replace(model=model)


def random_states(rng, n: int, count: int = 10):
    for _ in range(count):
        yield (rng.uniform(-np.pi, np.pi, n), rng.uniform(-3, 3, n), rng.uniform(-10, 10, n))


def one_joint_urdf(tmp_path: Path) -> Robot:
    """A single revolute joint about z (gravity does no work): I = izz + m·cx² = 0.1 kg·m²."""
    text = ('<robot name="one"><link name="base"/>'
            + LINK.format(name="l1", cx=0.2, mass=2.0, izz=0.02)
            + JOINT.format(name="j1", parent="base", child="l1", y=0.0) + "</robot>")
    path = tmp_path / "one.urdf"
    path.write_text(text)
    return load_urdf(path)


# --- dynamics: mj_inverse against Pinocchio ---------------------------------------------------

@pytest.mark.parametrize("name", ["two_link", "ur5", "panda"])
def test_mj_inverse_equals_rnea(name, rng):
    """mj_inverse = pin.rnea (M(q)a + C(q,v)v + g(q) + J_m a) to 1e-12 N·m at 10 random states,
    with a different armature on every joint in both engines (Panda with its fingers locked)."""
    robot = load_robot(name)
    robot = with_armature(robot, rng.uniform(0.01, 0.5, robot.nv))
    plant = MujocoPlant(robot, 1e-3)
    np.testing.assert_array_equal(plant.friction.armature, robot.model.armature)
    for q, v, a in random_states(rng, robot.nv):
        err = np.abs(plant.inverse_dynamics(q, v, a) - robot.inverse_dynamics(q, v, a)).max()
        assert err < RNEA_TOL, (name, err)


def test_locked_joints_fold_into_the_origin(rng):
    """A joint locked at a non-zero value moves its child: revolute joint2 of two_link at 0.7 rad
    and Panda's prismatic fingers at 0.03 / 0.02 m give the dynamics of pin.buildReducedModel."""
    full = load_robot("two_link")
    cases = [(full, {"joint2": 0.7})]
    locked = load_robot("panda")          # its fingers are mimic joints: load the full model raw
    full_model = pin.buildModelFromUrdf(str(locked.urdf_path))
    panda = Robot(full_model, "panda", locked.urdf_path, locked.package_dirs,
                  np.array(full_model.effortLimit, float))
    cases.append((panda, {"panda_finger_joint1": 0.03, "panda_finger_joint2": 0.02}))
    for base, locks in cases:
        q_lock = pin.neutral(base.model)
        for joint, value in locks.items():
            q_lock[base.model.joints[base.model.getJointId(joint)].idx_q] = value
        ids = [base.model.getJointId(j) for j in locks]
        reduced = pin.buildReducedModel(base.model, ids, q_lock)
        keep = [base.joint_names.index(j) for j in list(reduced.names)[1:]]
        robot = Robot(reduced, base.name, base.urdf_path, base.package_dirs,
                      base.effort_limit[keep], locked_joints=dict(locks))
        plant = MujocoPlant(robot, 1e-3)
        for q, v, a in random_states(rng, robot.nv, 5):
            err = np.abs(plant.inverse_dynamics(q, v, a) - robot.inverse_dynamics(q, v, a)).max()
            assert err < RNEA_TOL, (base.name, err)
        # the lock value matters: locked at 0 instead, the MuJoCo model is another arm, which
        # the plant's own check against Pinocchio refuses
        wrong = Robot(reduced, base.name, base.urdf_path, base.package_dirs,
                      base.effort_limit[keep], locked_joints={j: 0.0 for j in locks})
        with pytest.raises(RobotLoadError, match="does not reproduce"):
            MujocoPlant(wrong, 1e-3)


def test_joint_order_is_mapped_by_name(tmp_path, rng):
    """A Y-shaped tree whose joints MuJoCo numbers [b, c, a] (file order) and Pinocchio [a, b, c]
    (children by name): τ on joint 'a_joint' moves only that joint, and with per-joint armature
    mj_inverse = rnea in Pinocchio's q order."""
    tree = [("b_joint", "base", "linkb"), ("a_joint", "base", "linka"),
            ("c_joint", "linkb", "linkc")]
    text = ('<robot name="y"><link name="base"/>'
            + "".join(LINK.format(name=f"link{c}", cx=0.2, mass=1.0 + i, izz=0.03)
                      for i, c in enumerate("bac"))
            + "".join(JOINT.format(name=j, parent=p, child=c, y=0.1 * i)
                      for i, (j, p, c) in enumerate(tree)) + "</robot>")
    path = tmp_path / "y.urdf"
    path.write_text(text)
    robot = with_armature(load_urdf(path), [0.1, 0.2, 0.3])
    plant = MujocoPlant(robot, 1e-3)
    assert robot.joint_names == ["a_joint", "b_joint", "c_joint"]
    assert [plant.model.joint(j).name for j in range(3)] == ["b_joint", "c_joint", "a_joint"]
    assert plant.dof_index.tolist() == [2, 0, 1]
    for q, v, a in random_states(rng, 3, 5):
        assert np.abs(plant.inverse_dynamics(q, v, a)
                      - robot.inverse_dynamics(q, v, a)).max() < RNEA_TOL
    plant.reset(np.zeros(3), np.zeros(3))
    plant.step(np.array([1.0, 0.0, 0.0]))
    a_expected = robot.forward_dynamics(np.zeros(3), np.zeros(3), np.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(plant.v, a_expected * 1e-3, rtol=1e-3, atol=1e-12)
    assert plant.v[1] == 0.0 and plant.v[2] == 0.0    # linkb's branch is untouched


# --- friction ---------------------------------------------------------------------------------

def test_viscous_friction_decays_exponentially(tmp_path):
    """Free joint, no gravity torque, f_v = 0.5 N·m·s/rad, I = 0.1 + J_m 0.02 kg·m²:
    v(t) = v0·exp(−f_v t/I) matches at t = 1 s to 1e-10 relative (measured 1.1e-11 in v, 1e-13
    in q: RK4's truncation error, (h·f_v/I)⁵/120 ≈ 1e-14 per step over 1000 steps)."""
    robot = one_joint_urdf(tmp_path)
    inertia = robot.mass_matrix(np.zeros(1))[0, 0] + 0.02
    assert inertia == pytest.approx(0.12, rel=1e-12)
    plant = MujocoPlant(robot, 1e-3, viscous=0.5, armature=0.02)
    plant.reset([0.3], [2.0])
    for _ in range(1000):
        plant.step([0.0])
    expected = 2.0 * np.exp(-0.5 * 1.0 / inertia)
    assert plant.v[0] == pytest.approx(expected, rel=1e-10)
    assert plant.q[0] == pytest.approx(0.3 + 2.0 * inertia / 0.5 * (1 - np.exp(-0.5 / inertia)),
                                       rel=1e-10)


def test_frictionloss_is_a_soft_coulomb_constraint(tmp_path):
    """MuJoCo's frictionloss f_c compared with the ideal −f_c·sgn(q̇) (I = 0.1 kg·m², f_c = 1 N·m).

    MuJoCo solves it as a soft constraint: force f = −d·I·(a₀ + b·v) clipped to |f| ≤ f_c, with
    a₀ = τ/I the unconstrained acceleration, d = solimp[0] (0.9) and b = 2/(solimp[1]·solref[0])
    (2/(0.95·0.02 s) = 105 1/s). Hence:

    * at rest against |τ| < f_c the joint is *not* held: it creeps at the constant velocity
      v = (1 − d)·τ/(d·b·I) (5.28e-3 rad/s for τ = 0.5 N·m: 5.2 mrad after 1 s);
    * in motion above v* = f_c/(d·b·I) (0.106 rad/s) the force is exactly −f_c·sgn(q̇);
    * below v* it is a steep viscous law: an unforced joint decays as exp(−d·b·t)
      (time constant 10.6 ms) instead of stopping in finite time.

    Measured: creep velocity within 7e-10 of the formula, (τ − f_c)/I and f_c/I within 1e-15,
    the decay below v* within 3.4e-6 of exp(−d·b·t) (RK4 at h·d·b = 0.095).
    """
    robot = one_joint_urdf(tmp_path)
    inertia, f_c = 0.1, 1.0
    plant = MujocoPlant(robot, 1e-3, coulomb=f_c)
    d = plant.model.dof_solimp[0, 0]
    b = 2.0 / (plant.model.dof_solimp[0, 1] * plant.model.dof_solref[0, 0])
    assert (d, b) == pytest.approx((0.9, 2 / (0.95 * 0.02)))
    # at rest, |τ| < f_c: creep at a constant velocity
    plant.reset([0.0], [0.0])
    for _ in range(1000):
        plant.step([0.5])
    creep = (1 - d) * 0.5 / (d * b * inertia)
    assert plant.v[0] == pytest.approx(creep, rel=1e-8)
    assert plant.q[0] == pytest.approx(creep, rel=2e-2)     # ≈ creep·1 s after a 10 ms start
    # |τ| > f_c from rest: exactly (τ − f_c)/I
    plant.reset([0.0], [0.0])
    for _ in range(100):
        plant.step([1.5])
    assert plant.v[0] == pytest.approx((1.5 - f_c) / inertia * 0.1, rel=1e-6)
    # in motion above v*: deceleration exactly f_c/I
    v_star = f_c / (d * b * inertia)
    plant.reset([0.0], [1.0])
    for _ in range(50):
        plant.step([0.0])
    assert plant.v[0] > v_star
    assert plant.v[0] == pytest.approx(1.0 - f_c / inertia * 0.05, rel=1e-12)
    # below v*: exponential decay at rate d·b, no finite-time stop
    plant.reset([0.0], [0.5 * v_star])
    for _ in range(50):
        plant.step([0.0])
    assert plant.v[0] == pytest.approx(0.5 * v_star * np.exp(-d * b * 0.05), rel=1e-4)
    assert plant.v[0] > 0


def test_other_friction_models_and_bad_values_are_refused(two_link):
    with pytest.raises(ConfigError, match="'stribeck'.*valid: \\['viscous\\+coulomb'\\]"):
        MujocoPlant(two_link, 1e-3, friction_model="stribeck")
    with pytest.raises(ConfigError, match=r"coulomb \(-1, 0\) N·m must be finite and ≥ 0"):
        MujocoPlant(two_link, 1e-3, coulomb=[-1.0, 0.0])
    with pytest.raises(ConfigError, match="viscous .* has 3 values; two_link has 2 joints"):
        MujocoPlant(two_link, 1e-3, viscous=[1.0, 2.0, 3.0])
    with pytest.raises(ConfigError, match="dt = 0"):
        MujocoPlant(two_link, 0)


def test_a_urdf_mujoco_cannot_compile_is_one_robot_load_error(tmp_path):
    """A moving link without <inertial> (Pinocchio loads it with check=False) → one line."""
    text = ('<robot name="bad"><link name="base"/><link name="l1"/>'
            + JOINT.format(name="j1", parent="base", child="l1", y=0.0) + "</robot>")
    path = tmp_path / "bad.urdf"
    path.write_text(text)
    robot = load_urdf(path, check=False)
    with pytest.raises(RobotLoadError) as info:
        MujocoPlant(robot, 1e-3)
    message = str(info.value)
    assert message.startswith(f"{path}: MuJoCo could not compile the URDF: ")
    assert "mass and inertia of moving bodies" in message and "\n" not in message


def test_a_robot_whose_inertias_differ_from_its_urdf_is_refused(two_link):
    """MuJoCo sees the URDF only: a Robot with other parameters (+10 % on every inertial
    parameter by Robot.with_parameters) would be simulated without them, so it is refused."""
    changed = two_link.with_parameters(1.1 * two_link.standard_parameters())
    with pytest.raises(RobotLoadError, match="does not reproduce the Pinocchio model's inverse "
                                             "dynamics.*with_parameters"):
        MujocoPlant(changed, 1e-3)


def test_mj_inverse_includes_both_frictions(two_link):
    """mj_inverse − rnea = f_v·v + f_c·sgn(v) in fast motion (|v| ≥ 0.5 rad/s here)."""
    q, v, a = np.array([0.3, 0.4]), np.array([1.0, -0.5]), np.array([0.2, 0.1])
    plant = MujocoPlant(two_link, 1e-3, viscous=[2.0, 3.0], coulomb=[5.0, 1.0])
    np.testing.assert_allclose(plant.inverse_dynamics(q, v, a) - two_link.inverse_dynamics(q, v, a),
                               [2.0 * 1.0 + 5.0, 3.0 * -0.5 - 1.0], atol=1e-12)


def test_effort_and_position_limits_are_not_in_mujoco(two_link):
    """MuJoCo does not saturate or stop the arm: τ = 1000 N·m (≫ 15 N·m) on joint2 from q = 3 rad
    (its URDF limit is 3.14 rad) accelerates it by M⁻¹τ past the limit."""
    plant = MujocoPlant(two_link, 1e-3)
    assert not plant.model.jnt_limited.any() and not plant.model.jnt_actfrclimited.any()
    q0 = np.array([0.0, 3.0])
    tau = np.array([0.0, 1000.0])
    plant.reset(q0, np.zeros(2))
    for _ in range(100):
        plant.step(tau)
    assert plant.q[1] > 3.2


def test_an_unstable_state_propagates_instead_of_being_reset(two_link, tmp_path, monkeypatch):
    """A NaN torque makes q and v NaN (MuJoCo's auto-reset to q = 0 is off), so a closed loop
    stops as diverged instead of continuing from a reset arm. (MuJoCo logs its warning to
    MUJOCO_LOG.TXT in the working folder: run in a temporary one.)"""
    monkeypatch.chdir(tmp_path)
    plant = MujocoPlant(two_link, 1e-3)
    plant.reset([0.1, 0.2], [0.0, 0.0])
    plant.step([np.nan, 0.0])
    assert np.isnan(plant.q).all() and np.isnan(plant.v).all()
    plant.reset([0.1, 0.2], [0.0, 0.0])
    assert plant.q.tolist() == [0.1, 0.2] and plant.time == 0.0


# --- closed loop ------------------------------------------------------------------------------

def both_engines(spec: RunSpec):
    built = build_run(spec)
    options = replace(built.options, backend="numpy")
    pin_result = simulate(built.robot, built.controller, options, built.regressor)
    mj_result = simulate_mujoco(built.robot, built.controller, options,
                                regressor=built.regressor)
    return pin_result, mj_result


def test_two_engines_agree_on_two_link_20s():
    """two_link, AdaptiveOFT (recommended), T1, 20 s, sampled at 1 kHz, dt = 1 ms, frictionless:
    max |q_pinocchio − q_mujoco| ≤ 1e-12 rad (measured 1.2e-15 rad, a few ulps of q).

    Why so small: both engines take the same classical RK4 step of 1 ms with the same held
    τ_j, so their q and v updates are the same formula; they differ only in how the
    acceleration is computed (ABA in Pinocchio; CRB mass matrix, RNE bias and a sparse LDLᵀ
    solve in MuJoCo), i.e. by rounding, ~1e-16 relative per step. The closed loop is
    exponentially stable (the OFT gains contract tracking errors within a fraction of a
    second), so those per-step differences do not accumulate: they stay at the rounding level
    instead of growing like a chaotic open-loop arm. With encoder quantization the same
    rounding could flip a rare reading by one count; this run has exact measurements.
    """
    pin_result, mj_result = both_engines(RunSpec(sensor=SensorModel(sample_rate_hz=1000.0)))
    assert pin_result.status == mj_result.status == "ok"
    assert mj_result.t.shape == pin_result.t.shape == (20001,)
    np.testing.assert_array_equal(mj_result.t, pin_result.t)
    assert np.abs(pin_result.q - mj_result.q).max() < TWO_ENGINE_TOL
    assert np.abs(pin_result.v - mj_result.v).max() < 1e3 * TWO_ENGINE_TOL
    assert np.abs(pin_result.tau_applied - mj_result.tau_applied).max() < 1e-9
    # same result layout and configuration, plus the plant
    for name in ("q", "v", "q_desired", "tau_cmd", "tau_applied", "theta_hat", "filter_output",
                 "controller_state", "theta_true"):
        assert getattr(mj_result, name).shape == getattr(pin_result, name).shape, name
    plant = mj_result.config.pop("plant")
    assert pin_result.config.pop("plant")["engine"] == "pinocchio"
    assert set(mj_result.config) == set(pin_result.config)
    assert mj_result.config["simulation"] == pin_result.config["simulation"]
    assert plant["engine"] == "mujoco" and plant["timestep_s"] == 1e-3
    assert plant["integrator"] == "RK4" and plant["coulomb_Nm"] == [0.0, 0.0]
    pm, mm = pin_result.metrics(), mj_result.metrics()
    for key in ("final_error_rad", "rms_error_rad", "max_error_after_5s_rad"):
        assert mm[key] == pytest.approx(pm[key], rel=1e-9), key
    assert mm["settling_time_s"] == pm["settling_time_s"]


def test_two_engines_agree_on_ur5_3s():
    """UR5, AdaptiveOFT (margin-sized gains), home trajectory, 3 s at 1 kHz: ≤ 1e-12 rad
    (measured 1.6e-15 rad over 5 s). Same reasons as on two_link."""
    pin_result, mj_result = both_engines(RunSpec(robot="ur5", duration=3.0,
                                                 sensor=SensorModel(sample_rate_hz=1000.0)))
    assert pin_result.status == mj_result.status == "ok"
    assert np.abs(pin_result.q - mj_result.q).max() < TWO_ENGINE_TOL


def test_sensor_pipeline_matches_the_pinocchio_loop():
    """Quantization (2¹⁶ counts), noise (1e-4 rad, seed 3), a 2-sample delay and 2 RK4 steps
    per sample (500 Hz, dt = 1 ms): the same readings y_j and states on both engines, 1 s.
    The readings are not in a result; τ_cmd and the filter output ϑ, both built from them, are
    compared instead: a reading off by one count (9.6e-5 rad) or by another noise draw would
    move them far beyond these tolerances."""
    sensor = SensorModel(sample_rate_hz=500.0, encoder_counts_per_rev=2 ** 16,
                         noise_std_rad=1e-4, delay_samples=2, seed=3)
    pin_result, mj_result = both_engines(RunSpec(duration=1.0, sensor=sensor))
    assert mj_result.config["plant"]["timestep_s"] == 1e-3
    assert np.abs(pin_result.filter_output - mj_result.filter_output).max() < 1e-12
    assert np.abs(pin_result.tau_cmd - mj_result.tau_cmd).max() < 1e-9
    assert np.abs(pin_result.q - mj_result.q).max() < TWO_ENGINE_TOL


def test_post_sample_controller_matches_the_pinocchio_loop(two_link):
    """PD with finite-difference velocity (its memory is set by post_sample) at 1 kHz, 1 s."""
    trajectory = paper_trajectory("T1")
    ctrl = PDFiniteDifference(trajectory, PDGains.from_oft(two_link_preset("recommended")), 1e-3)
    options = SimulationOptions(duration=1.0, sensor=SensorModel(sample_rate_hz=1000.0),
                                backend="numpy")
    pin_result = simulate(two_link, ctrl, options)
    mj_result = simulate_mujoco(two_link, ctrl, options)
    assert np.abs(pin_result.q - mj_result.q).max() < TWO_ENGINE_TOL
    assert np.abs(pin_result.controller_state - mj_result.controller_state).max() < 1e-12


def test_oracle_controller_gets_the_held_true_velocity(two_link, closed_form):
    """Computed-torque oracle (true v sampled with q, exact model) at 1 kHz, 1 s."""
    gains = ComputedTorqueGains.from_oft(two_link_preset("recommended"))
    ctrl = ComputedTorqueOracle(closed_form, paper_trajectory("T1"), gains,
                                closed_form.true_parameters(two_link))
    options = SimulationOptions(duration=1.0, sensor=SensorModel(sample_rate_hz=1000.0),
                                q0_offset=(0.02, -0.01), backend="numpy")
    pin_result = simulate(two_link, ctrl, options)
    mj_result = simulate_mujoco(two_link, ctrl, options)
    assert np.abs(pin_result.q - mj_result.q).max() < TWO_ENGINE_TOL


def test_divergence_stops_the_run_like_simulate():
    """An error bound of 1e-4 rad is crossed early: both stop at the same step, same message."""
    built = build_run(RunSpec(duration=2.0, sensor=SensorModel(sample_rate_hz=1000.0)))
    options = replace(built.options, error_bound=1e-4, backend="numpy")
    pin_result = simulate(built.robot, built.controller, options)
    mj_result = simulate_mujoco(built.robot, built.controller, options)
    assert pin_result.status == mj_result.status == "diverged"
    assert mj_result.message == pin_result.message
    assert mj_result.t.shape == pin_result.t.shape and mj_result.t[-1] < 2.0


def test_friction_reaches_the_closed_loop_and_its_config():
    """1 s on two_link with f_v = (2, 0.5) N·m·s/rad, f_c = (3, 1) N·m: the plant is recorded in
    config["plant"], and the feedback reacts to it: the applied torque differs from the
    frictionless run's by more than 0.1 N·m."""
    built = build_run(RunSpec(duration=1.0, sensor=SensorModel(sample_rate_hz=1000.0)))
    plain = simulate_mujoco(built.robot, built.controller, built.options)
    rough = simulate_mujoco(built.robot, built.controller, built.options,
                            viscous=[2.0, 0.5], coulomb=[3.0, 1.0])
    assert plain.status == rough.status == "ok"
    plant = rough.config["plant"]
    assert plant["viscous_Nms_per_rad"] == [2.0, 0.5] and plant["coulomb_Nm"] == [3.0, 1.0]
    assert plant["friction_model"] == "viscous+coulomb"
    assert np.abs(rough.tau_applied - plain.tau_applied).max() > 0.1


def test_continuous_time_and_numba_are_refused(two_link):
    built = build_run(RunSpec(duration=0.1))
    with pytest.raises(ConfigError, match="sample_rate_hz"):
        simulate_mujoco(built.robot, built.controller, built.options)
    pd = build_run(RunSpec(duration=0.1, controller="pd_fd"))      # no compiled law
    options = replace(pd.options, sensor=SensorModel(sample_rate_hz=1000.0), backend="numba")
    with pytest.raises(ConfigError, match="backend 'numba' is not available on the mujoco plant"):
        simulate_mujoco(pd.robot, pd.controller, options)


def test_compiled_law_on_mujoco_equals_the_numpy_loop():
    """The compiled OFT law with MuJoCo as the plant step (kernels.integrate_external) gives the
    numpy MuJoCo loop's q to 1e-12 rad (two_link, T1, 2 s at 1 kHz, exact sensor; measured
    ≈ 1e-15 over 20 s): the same steps, only the law's sums in another order."""
    built = build_run(RunSpec(duration=2.0, sensor=SensorModel(sample_rate_hz=1000.0)))
    compiled = simulate_mujoco(built.robot, built.controller, built.options)
    reference = simulate_mujoco(built.robot, built.controller,
                                replace(built.options, backend="numpy"))
    assert compiled.config["simulation"]["backend"] == "numba"
    assert reference.config["simulation"]["backend"] == "numpy"
    assert np.abs(compiled.q - reference.q).max() < 1e-12
    assert compiled.metrics()["final_error_rad"] == pytest.approx(
        reference.metrics()["final_error_rad"], rel=1e-9)
