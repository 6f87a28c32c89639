"""Baselines of docs/theory.md §6 against independent truths (closed forms, Pinocchio, Lyapunov)."""

from __future__ import annotations

import dataclasses
import inspect

import numpy as np
import pytest

from oft_control import (BaseParameterRegressor, SimulationOptions, TwoLinkRegressor, load_robot,
                         paper_trajectory, simulate, two_link_preset)
from oft_control.controllers import (CONTROLLER_CLASSES, ComputedTorqueGains,
                                     ComputedTorqueOracle, LinearFilterAdaptiveOFB,
                                     LinearFilterGains, OracleController, PDFiniteDifference,
                                     PDFiniteDifferenceGravity, PDGains, SlotineLiGains,
                                     SlotineLiOracle, slotine_li_regressor)
from oft_control.errors import ConfigError
from oft_control.simulation.sensor import SensorModel

OFT = two_link_preset("recommended")


@pytest.fixture(scope="module")
def arm():
    robot = load_robot("two_link")
    reg = TwoLinkRegressor()
    return robot, reg, paper_trajectory("T1"), reg.true_parameters(robot)


def test_registered_names_are_exactly_the_issue_names():
    assert set(CONTROLLER_CLASSES) == {"adaptive_oft", "oft_fixed_model", "lf_adaptive_ofb",
                                       "pd_fd", "pd_fd_gravity", "computed_torque_oracle",
                                       "slotine_li_oracle"}


def test_only_oracles_can_read_velocity(arm):
    """Output-feedback controllers' evaluate takes (ref, q_meas, z); oracles refuse it."""
    robot, reg, traj, theta = arm
    for name, cls in CONTROLLER_CLASSES.items():
        params = list(inspect.signature(cls.evaluate).parameters)
        if issubclass(cls, OracleController):
            assert "v" in inspect.signature(cls.evaluate_with_velocity).parameters
        else:
            assert params == ["self", "ref", "q_meas", "z"], name
    ct = ComputedTorqueOracle(reg, traj, ComputedTorqueGains.from_oft(OFT), theta)
    ref = ct.reference(0.0)
    with pytest.raises(TypeError, match="true velocity"):
        ct.evaluate(ref, ref.q, ct.initial_state(ref, ref.q))


def test_computed_torque_exact_model_tracks_to_machine_precision(arm):
    """Exact model, q(0) = q_d(0): ë + 2ζωė + ω²e = 0 keeps e ≡ 0 (measured ≈ 3e-12 rad, 3 s)."""
    robot, reg, traj, theta = arm
    ct = ComputedTorqueOracle(reg, traj, ComputedTorqueGains.from_oft(OFT), theta)
    r = simulate(robot, ct, SimulationOptions(duration=3.0), reg)
    assert r.status == "ok"
    assert np.abs(r.tracking_error).max() < 1e-9


def test_computed_torque_error_follows_the_closed_form(arm):
    """From e(0) = e0, ė(0) = 0 (q̇_d(0) = 0), critical damping: e(t) = e0 (1 + ωt) e^{−ωt}."""
    robot, reg, traj, theta = arm
    robot = robot.with_effort_limit([1e6, 1e6])
    w = np.array([10.0, 6.0])
    gains = ComputedTorqueGains(natural_frequency=w, damping_ratio=np.ones(2))
    e0 = np.array([0.05, -0.03])
    r = simulate(robot, ComputedTorqueOracle(reg, traj, gains, theta),
                 SimulationOptions(duration=1.5, q0_offset=tuple(-e0)), reg)
    t = r.t[:, None]
    expected = e0 * (1 + w * t) * np.exp(-w * t)
    assert np.abs(r.tracking_error - expected).max() < 1e-8


@pytest.mark.parametrize("which", ["closed_form", "pinocchio_base"])
def test_slotine_li_regressor_matches_pinocchio(arm, which):
    """Y_SL θ = M(q) q̈_r + C(q, q̇) q̇_r + g(q) at 50 random states (≤ 1e-9 N·m), by three calls;
    the naive Y(q, q̇_r, q̈_r) gives C(q, q̇_r) q̇_r instead and differs."""
    robot, _, _, _ = arm
    reg = TwoLinkRegressor() if which == "closed_form" else BaseParameterRegressor(robot)
    theta = reg.true_parameters(robot)
    rng = np.random.default_rng(7)
    naive_gap = 0.0
    for _ in range(50):
        q, v, v_r, a_r = (rng.uniform(-2, 2, 2) for _ in range(4))
        truth = (robot.mass_matrix(q) @ a_r + robot.coriolis_matrix(q, v) @ v_r
                 + robot.gravity(q))
        assert np.abs(slotine_li_regressor(reg, q, v, v_r, a_r) @ theta - truth).max() < 1e-9
        naive_gap = max(naive_gap, np.abs(reg.matrix(q, v_r, a_r) @ theta - truth).max())
    assert naive_gap > 1e-2
    # batched form (T, n) gives the same rows
    q, v, v_r, a_r = (rng.uniform(-2, 2, (4, 2)) for _ in range(4))
    batch = slotine_li_regressor(reg, q, v, v_r, a_r)
    assert np.allclose(batch[2], slotine_li_regressor(reg, q[2], v[2], v_r[2], a_r[2]), atol=1e-12)


def test_slotine_li_lyapunov_function_never_increases(arm):
    """V = ½ sᵀM(q)s + ½ θ̃ᵀΓ⁻¹θ̃ has V̇ = −sᵀK_D s ≤ 0 (no torque limit, θ̂(0) = 0.8θ, offset)."""
    robot, reg, traj, theta = arm
    robot = robot.with_effort_limit([1e6, 1e6])
    gains = SlotineLiGains.from_oft(OFT).validated(2, 5)
    ctrl = SlotineLiOracle(reg, traj, gains, 0.8 * theta)
    r = simulate(robot, ctrl, SimulationOptions(duration=2.0, q0_offset=(0.05, -0.05)), reg)
    e, e_dot = r.tracking_error, r.qd_desired - r.v
    s = e_dot + gains.error_slope * e
    theta_err = r.theta_hat - theta
    v_lyap = np.array([0.5 * si @ robot.mass_matrix(qi) @ si for si, qi in zip(s, r.q)]) \
        + 0.5 * np.sum(theta_err ** 2 / gains.adaptation_gain, axis=1)
    assert v_lyap[-1] < 0.2 * v_lyap[0]
    assert np.diff(v_lyap).max() < 1e-9 * v_lyap[0]


def test_lf_adaptive_ofb_update_law_is_the_velocity_free_form(arm):
    """θ̂̇ (finite difference of the logged θ̂) = Γ Y_dᵀ(dq̃/dt + q̃ + e_f) with the true velocity."""
    robot, reg, traj, theta = arm
    ctrl = LinearFilterAdaptiveOFB(reg, traj, LinearFilterGains.from_oft(OFT), 0.8 * theta)
    r = simulate(robot, ctrl, SimulationOptions(duration=1.0, q0_offset=(0.02, -0.02)), reg)
    ref = ctrl.reference(r.t)
    e, e_dot = r.tracking_error, r.qd_desired - r.v
    e_f = r.filter_output
    rate = ctrl.gains.adaptation_gain * np.einsum("tij,ti->tj", ref.regressor, e_dot + e + e_f)
    fd = (r.theta_hat[2:] - r.theta_hat[:-2]) / (r.t[2:] - r.t[:-2])[:, None]
    late = r.t[1:-1] >= 0.2                        # after the filter's fast start transient
    assert np.abs(fd - rate[1:-1])[late].max() < 1e-4 * np.abs(rate).max()


def test_lf_adaptive_ofb_converges_without_torque_limits(arm):
    """Two-link arm, no torque limit, q̃(0) = 0.2 rad, θ̂(0) = 0.8θ, default gains: the error
    decays (measured max|q̃|: 0.067 rad at 3 s, 0.019 at 6 s; 3.3e-3 at 10 s)."""
    robot, reg, traj, theta = arm
    robot = robot.with_effort_limit([1e6, 1e6])
    ctrl = LinearFilterAdaptiveOFB(reg, traj, LinearFilterGains.from_oft(OFT), 0.8 * theta)
    r = simulate(robot, ctrl, SimulationOptions(duration=6.0, q0_offset=(0.2, 0.2)), reg)
    err = np.abs(r.tracking_error).max(axis=1)
    assert r.status == "ok"
    assert err[r.t >= 5.0].max() < 0.03
    assert err[-1] < err[r.t >= 3.0][0] / 3


def test_pd_fd_discrete_law_and_quantization_spike(arm):
    """τ_k = K_p q̃_k + K_d(q̇_d,k − (q_k − q_{k−1})/T_s); one encoder count is a K_d·step/T_s spike."""
    robot, reg, traj, theta = arm
    gains = PDGains(stiffness=np.array([600.0, 100.0]), damping=np.array([180.0, 30.0]))
    ts = 1e-3
    ctrl = PDFiniteDifference(traj, gains, ts)
    ref = ctrl.reference(0.4)
    q_prev = ref.q - np.array([0.01, 0.02])
    z = ctrl.initial_state(ref, q_prev)
    tau0, _ = ctrl.evaluate(ref, q_prev, z)
    assert np.allclose(tau0, gains.stiffness * (ref.q - q_prev) + gains.damping * ref.qd)  # v̂_0 = 0
    z = ctrl.post_sample(ref, q_prev, z)
    q_now = q_prev + np.array([3e-4, -1e-4])
    tau1, _ = ctrl.evaluate(ref, q_now, z)
    expected = gains.stiffness * (ref.q - q_now) + gains.damping * (ref.qd - (q_now - q_prev) / ts)
    assert np.allclose(tau1, expected, rtol=1e-12, atol=1e-12)
    sensor = SensorModel(sample_rate_hz=1000, encoder_counts_per_rev=2 ** 16)
    step = 2 * np.pi / 2 ** 16
    qa = sensor.quantize(np.array([0.3, 0.3]))
    za = ctrl.post_sample(ref, qa, z)
    spike = ctrl.evaluate(ref, qa, za)[0] - ctrl.evaluate(ref, qa + step, za)[0]
    assert np.allclose(spike, gains.damping * step / ts + gains.stiffness * step)


def test_pd_fd_continuous_analogue_is_the_dirty_derivative(arm):
    """In continuous time ṗ = (q − p)/T_s = v̂: on a ramp q = c·t, v̂ → c (first-order lag)."""
    _, _, traj, _ = arm
    ctrl = PDFiniteDifference(traj, PDGains.from_oft(OFT), 0.01)
    c = np.array([0.5, -0.2])
    p = np.zeros(2)
    ref = ctrl.reference(0.0)
    for k in range(2000):                       # forward Euler at 0.1 ms over 0.2 s = 20 T_s
        _, p_dot = ctrl.evaluate(ref, c * k * 1e-4, p)
        p = p + 1e-4 * p_dot
    assert np.allclose(ctrl.velocity_estimate(c * 2000 * 1e-4, p), c, rtol=1e-6)


def test_pd_fd_gravity_adds_the_model_gravity(arm):
    """pd_fd_gravity − pd_fd = Y(q_d, 0, 0) θ_model = g(q_d) for the exact model (Pinocchio)."""
    robot, reg, traj, theta = arm
    gains = PDGains.from_oft(OFT)
    plain, grav = PDFiniteDifference(traj, gains, 1e-3), PDFiniteDifferenceGravity(reg, traj, gains, 1e-3, theta)
    r1, r2 = plain.reference(0.7), grav.reference(0.7)
    q = r1.q + 0.01
    d = grav.evaluate(r2, q, grav.initial_state(r2, q))[0] - plain.evaluate(r1, q, plain.initial_state(r1, q))[0]
    assert np.allclose(d, robot.gravity(r1.q), atol=1e-9)


def test_baseline_gain_errors_name_the_gain(arm):
    _, reg, traj, theta = arm
    with pytest.raises(ConfigError, match="stiffness"):
        PDFiniteDifference(traj, PDGains(stiffness=[1.0, 2.0, 3.0], damping=[1.0, 1.0]), 1e-3)
    with pytest.raises(ConfigError, match="adaptation_gain"):
        SlotineLiOracle(reg, traj, dataclasses.replace(SlotineLiGains.from_oft(OFT),
                                                       adaptation_gain=[1.0, 2.0]), theta)
    with pytest.raises(ConfigError, match="sample_period"):
        PDFiniteDifference(traj, PDGains.from_oft(OFT), 0.0)


def _sampled_supported() -> bool:
    return any(f.name == "sensor" for f in dataclasses.fields(SimulationOptions))


@pytest.mark.skipif(not _sampled_supported(), reason="the simulator has no sampled mode yet "
                    "(SimulationOptions.sensor comes with the speed branch)")
def test_pd_fd_gravity_sampled_closed_loop(arm):
    """1 kHz, 16-bit encoder, exact gravity model: PD stays within 0.1 rad of T1 (4 s; measured
    0.05 rad: PD without an inertia model lags), and the
    held torque uses the true finite difference (y_k − y_{k−1})/T_s of the quantized samples
    (this needs the simulator to call `post_sample` at sample instants)."""
    robot, reg, traj, theta = arm
    gains = PDGains.from_oft(OFT)
    ctrl = PDFiniteDifferenceGravity(reg, traj, gains, 1e-3, theta)
    sensor = SensorModel(sample_rate_hz=1000, encoder_counts_per_rev=2 ** 16)
    r = simulate(robot, ctrl, SimulationOptions(duration=4.0, dt=1e-3, sensor=sensor), reg)
    assert r.status == "ok"
    assert np.abs(r.tracking_error).max() < 0.1
    y = sensor.quantize(r.q)
    ref = ctrl.reference(r.t)
    expected = (gains.stiffness * (ref.q - y)[1:]
                + gains.damping * (ref.qd[1:] - (y[1:] - y[:-1]) / 1e-3) + ref.torque[1:])
    assert np.allclose(r.tau_cmd[1:], expected, atol=1e-9)


def test_default_gains_without_a_gains_class_is_a_config_error():
    """A controller class that declares no gains_class: `default_gains` raises a ConfigError
    naming it (before: AttributeError, 'NoneType' object has no attribute 'from_oft')."""
    from oft_control.controllers.base import Controller

    class Bare(Controller):
        name = "bare"

    with pytest.raises(ConfigError, match="controller 'bare' has no gains_class"):
        Bare.default_gains(None)
