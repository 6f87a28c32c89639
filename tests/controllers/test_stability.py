"""The sampled-data stability bound (docs/theory.md §8): the loop matrix against the closed-form
characteristic polynomial, the continuous-time limit, the effective inertia of the two-link
arm in closed form, the bound against the simulator, and the checks that `build_run` makes."""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np
import pytest

from oft_control.controllers.gains import OFTGains
from oft_control.controllers.sizing import (GainSizing, check_sampled_gains, margin_sized_gains,
                                            required_sample_rate)
from oft_control.controllers.stability import (ArmPostures, SampledLoop, arm_loop_matrix,
                                               arm_stability_bound, effective_inertia,
                                               loop_matrix, spectral_radius, stability_factor)
from oft_control.errors import ConfigError
from oft_control.experiments.run_spec import RunSpec, build_run, simulate_built
from oft_control.simulation import SensorModel, SimulationOptions

SIGMA, A, B = 10.0, 30.0, 90.0


def closed_form_roots(m, k_damping, k_stiffness, period, delay):
    """Roots of 2M z^d (z−1)²(z−a) + T²(z+1)[K_ϑ B (z−1) + K_σ σ (z−a)], a = e^{−AT}: the
    ZOH double integrator T²(z+1)/(2M(z−1)²) closed by the held filter B(z−1)/(z−a)."""
    z, a = np.poly1d([1.0, 0.0]), np.exp(-A * period)
    p = (2 * m * z ** delay * (z - 1) ** 2 * (z - a)
         + period ** 2 * (z + 1) * (k_damping * B * (z - 1) + k_stiffness * SIGMA * (z - a)))
    return p.r


@pytest.mark.parametrize("delay", [0, 1, 3])
def test_loop_matrix_matches_the_closed_form_polynomial(delay):
    """Eigenvalues of the transition matrix = roots of the closed-form polynomial (1e-9)."""
    m, kd, ks, period = 0.585, 10.0, 10.0, 1e-3     # two-link joint 2, `recommended` gains
    eig = np.linalg.eigvals(loop_matrix(m, kd, ks, SIGMA, A, B, period, delay))
    roots = closed_form_roots(m, kd, ks, period, delay)
    np.testing.assert_allclose(np.sort_complex(eig), np.sort_complex(roots), atol=1e-9)


def test_fast_sampling_tends_to_the_continuous_roots():
    """T → 0: ln(eigenvalues)/T → the roots s of M s³ + M A s² + (K_ϑB + K_σσ)s + K_σσA, the
    error shrinking like T (the hold's half-sample lag): < 1e-4 relative at T = 1 µs, ten
    times smaller than at 10 µs (±20 %)."""
    m, kd, ks = 0.05, 3.0, 2.0
    s = np.sort_complex(np.roots([m, m * A, kd * B + ks * SIGMA, ks * SIGMA * A]))
    err = []
    for period in (1e-5, 1e-6):
        eig = np.linalg.eigvals(loop_matrix(m, kd, ks, SIGMA, A, B, period))
        err.append(np.max(np.abs(np.sort_complex(np.log(eig) / period) - s) / np.abs(s)))
    assert err[1] < 1e-4
    assert err[1] / err[0] == pytest.approx(0.1, rel=0.2)


def test_a_fast_actuator_lag_is_the_loop_without_lag():
    """T_a = 1e-9 s: the lag's pole sits at ≈ 0 and the others are the lag-free loop's (1e-6)."""
    m, kd, ks, period = 0.585, 10.0, 10.0, 1e-3
    plain = np.sort_complex(np.linalg.eigvals(loop_matrix(m, kd, ks, SIGMA, A, B, period)))
    lagged = np.linalg.eigvals(loop_matrix(m, kd, ks, SIGMA, A, B, period, lag=1e-9))
    lagged = np.sort_complex(lagged[np.abs(lagged) > 1e-6])
    np.testing.assert_allclose(lagged, plain, atol=1e-6)
    slow = spectral_radius(loop_matrix(m, 20 * kd, 20 * ks, SIGMA, A, B, period, lag=5e-3))
    assert slow > spectral_radius(loop_matrix(m, 20 * kd, 20 * ks, SIGMA, A, B, period))


def test_stability_factor_brackets_the_limit_and_scales_with_inertia():
    """g* is stable, 1.002 g* is not; the loop depends on K/M only, so g* ∝ M; at 1 kHz the fast
    mode √(k*(B+σ)/M) at the limit is ≈ 231 rad/s (d = 0), a delay of one sample lowers it."""
    loop = SampledLoop(1e-3)
    g = stability_factor(0.585, 10.0, 10.0, SIGMA, A, B, loop)
    assert spectral_radius(loop_matrix(0.585, 10 * g, 10 * g, SIGMA, A, B, 1e-3)) < 1
    assert spectral_radius(loop_matrix(0.585, 10.03 * g, 10.03 * g, SIGMA, A, B, 1e-3)) > 1
    g2 = stability_factor(2 * 0.585, 10.0, 10.0, SIGMA, A, B, loop)
    assert g2 == pytest.approx(2 * g, rel=5e-3)
    k_star = stability_factor(1.0, 1.0, 1.0, SIGMA, A, B, loop)
    assert np.sqrt(k_star * (B + SIGMA)) == pytest.approx(231, abs=1)
    assert stability_factor(1.0, 1.0, 1.0, SIGMA, A, B, SampledLoop(1e-3, 1)) < k_star / 2


@pytest.mark.parametrize("delay", [0, 2])
def test_the_arm_loop_decouples_into_modes(delay):
    """Whole-arm loop on a random M (n = 4), K_ϑ = K_σ = K: its eigenvalues are the union of the
    one-joint loops with K/M = each eigenvalue of M⁻¹K (modal decoupling, 1e-10); with a
    diagonal M and different gains, filters and lags per joint: the union of the joints' loops."""
    rng = np.random.default_rng(0)
    r = rng.standard_normal((4, 4))
    m_inv = np.linalg.inv(r @ r.T + 0.5 * np.eye(4))
    k, loop = np.array([3.0, 1.0, 2.0, 0.5]), SampledLoop(1e-3, delay)
    eig = np.linalg.eigvals(arm_loop_matrix(m_inv, k, k, SIGMA, A, B, loop))
    modes = np.linalg.eigvals(m_inv @ np.diag(k)).real
    ref = np.concatenate([np.linalg.eigvals(loop_matrix(1 / lam, 1.0, 1.0, SIGMA, A, B, 1e-3,
                                                        delay)) for lam in modes])
    np.testing.assert_allclose(np.sort_complex(eig), np.sort_complex(ref), atol=1e-10)
    m_ii, kd, ks = np.array([1.0, 2.0, 0.5, 0.1]), np.arange(1.0, 5.0), np.arange(4.0, 0.0, -1)
    a_f, b_f = np.array([30, 20, 10, 5.0]), np.array([90, 80, 70, 60.0])
    lags = (4e-3, 1e-3, 2e-3, 5e-3)
    lagged = SampledLoop(1e-3, delay, lags)
    eig = np.linalg.eigvals(arm_loop_matrix(np.diag(1 / m_ii), kd, ks, SIGMA, a_f, b_f, lagged))
    ref = np.concatenate([np.linalg.eigvals(loop_matrix(m_ii[i], kd[i], ks[i], SIGMA, a_f[i],
                                                        b_f[i], 1e-3, delay, lags[i]))
                          for i in range(4)])
    np.testing.assert_allclose(np.sort_complex(eig), np.sort_complex(ref), atol=1e-10)


def test_effective_inertia_of_the_two_link_arm_in_closed_form(two_link):
    """min over T1 of 1/(M⁻¹)_ii = det M / M_jj with M11 = θ1+θ3+2θ2c2, M12 = θ1+θ2c2,
    M22 = θ1 (θ = 1.6667, 2.5, 8.3333): the closed form on the same postures (1e-9 relative)."""
    from oft_control.trajectory import paper_trajectory

    traj = paper_trajectory("T1")
    got = effective_inertia(two_link, traj, 20.0, samples=201)
    q2 = traj.evaluate(np.linspace(0, 20, 201)).q[:, 1]
    t1, t2, t3 = 5 / 3, 2.5, 25 / 3
    m11, m12, m22 = t1 + t3 + 2 * t2 * np.cos(q2), t1 + t2 * np.cos(q2), t1
    det = m11 * m22 - m12 ** 2
    np.testing.assert_allclose(got, [np.min(det / m22), np.min(det / m11)], rtol=1e-9)
    assert got[1] < 0.36 * two_link.mass_matrix(traj.offset)[1, 1]   # far below M_22 = 1.667


def test_the_bound_predicts_the_simulator_on_the_two_link_arm():
    """Exact fixed model, `recommended` gains: the whole-arm bound puts the stability limit at
    f* ≈ 59.5 Hz (joint by joint on the effective inertias it would be 42 Hz: the coupling
    matters). The full nonlinear sampled simulation, 6 s from a 2 mrad offset: at 0.84 f*
    (50 Hz) the error grows, its max over 2–6 s above 3× that of the first second; at 1.26 f*
    (75 Hz) it decays, below the first second's."""
    spec = RunSpec(controller="oft_fixed_model", theta0_scale=1.0, duration=6.0,
                   q0_offset=(0.0, 0.002))
    built = build_run(spec)
    postures = ArmPostures.along(built.robot, built.trajectory, 6.0)
    f_star = required_sample_rate(built.controller.gains, postures, SampledLoop(1e-3), 1.0)
    assert 55 < f_star < 64
    growth = {}
    for rate in (50.0, 75.0):
        options = SimulationOptions(duration=6.0, sensor=SensorModel(sample_rate_hz=rate),
                                    q0_offset=(0.0, 0.002)).validated(2)
        r = simulate_built(replace(built, options=options))
        e = np.abs(r.tracking_error).max(axis=1)
        assert r.status == "ok"
        growth[rate] = e[r.t >= 2.0].max() / e[r.t < 1.0].max()
    assert growth[50.0] > 3.0
    assert growth[75.0] < 1.0


def _postures(m_inv):
    return ArmPostures(np.zeros(1), np.asarray(m_inv, float)[None])


def test_sampled_sizing_keeps_the_margin_and_continuous_sizing_is_unchanged():
    """Continuous time: K_i = min(share·margin, M_ii ω²/(B+σ)) as before. Sampled, on a
    diagonal M (decoupled joints): a joint above the bound gets exactly k*·M_ii/g_m (k* the
    one-joint limit of K/M, g_m = 4), the others keep their gains; on a coupled M the arm keeps
    g* ≥ g_m and the joint that carries the fast mode is lowered most."""
    limit, peak = np.array([50.0, 50.0, 20.0]), np.array([10.0, 20.0, 0.5])
    m_ii, loop = np.array([0.15, 0.4, 0.002]), SampledLoop(1e-3)
    plain = margin_sized_gains(limit, peak, m_ii, [1.0, 2.0])
    np.testing.assert_allclose(plain.k_damping, np.minimum(0.25 * (limit - peak),
                                                           m_ii * 80 ** 2 / 100))
    m_eff = np.array([0.0097, 0.26, 0.002])
    sized = margin_sized_gains(limit, peak, m_ii, [1.0, 2.0], loop=loop,
                               postures=_postures(np.diag(1 / m_eff)))
    k_star = stability_factor(1.0, 1.0, 1.0, SIGMA, A, B, loop)
    g_m = GainSizing().stability_margin
    assert sized.k_damping[0] == pytest.approx(k_star * m_eff[0] / g_m, rel=5e-3)
    np.testing.assert_allclose(sized.k_damping[1:], plain.k_damping[1:])
    coupled = np.array([[1 / 0.0097, -15.0, 0.0], [-15.0, 1 / 0.26, 0.0], [0.0, 0.0, 500.0]])
    sized = margin_sized_gains(limit, peak, m_ii, [1.0, 2.0], loop=loop,
                               postures=_postures(coupled))
    bound = arm_stability_bound(sized.validated(3, 2), _postures(coupled), loop)
    assert bound.factor >= g_m * 0.99
    ratio = sized.k_damping / plain.k_damping
    assert ratio[0] == ratio.min() < 1
    with pytest.raises(ConfigError, match="stability_margin"):
        GainSizing(stability_margin=0.5)


def test_gains_beyond_the_bound_are_refused_and_thin_ones_warned(caplog):
    """--gain beyond the limit on the UR5's last wrist joint: refused before simulating, naming
    the joint, the bound and what to change; between the limit and the margin: a warning."""
    spec = RunSpec(robot="ur5", duration=2.0, sensor=SensorModel(sample_rate_hz=1000.0))
    built = build_run(spec)
    m_eff = effective_inertia(built.plant.robot, built.trajectory, 2.0)
    k_star = stability_factor(m_eff[5], 1.0, 1.0, SIGMA, A, B, SampledLoop(1e-3))
    k = list(built.controller.gains.k_damping)
    with pytest.raises(ConfigError) as info:
        build_run(replace(spec, gains={"k_damping": k[:5] + [1.3 * k_star],
                                       "k_stiffness": k[:5] + [1.3 * k_star]}))
    text = str(info.value)
    for part in ("is unstable", "moves joints wrist_3_joint (", "--gain k_damping=",
                 "--sample-rate", "oft tune", "1000 Hz", "effective inertia"):
        assert part in text
    with caplog.at_level(logging.WARNING):
        build_run(replace(spec, gains={"k_damping": k[:5] + [0.7 * k_star],
                                       "k_stiffness": k[:5] + [0.7 * k_star]}))
    assert "keeps less than the gain margin 2" in caplog.text and "wrist_3_joint" in caplog.text


def test_the_factor_a_search_can_use():
    """`sampled_stability_factor` of a built run: ∞ in continuous time; sampled, the g* of the
    gains given (2× the gains: half the factor, within the 0.2 % bisection)."""
    from oft_control.experiments.run_spec import sampled_stability_factor

    assert sampled_stability_factor(build_run(RunSpec(duration=1.0)), None) == float("inf")
    built = build_run(RunSpec(duration=1.0, sensor=SensorModel(sample_rate_hz=1000.0)))
    g = built.controller.gains
    factor = sampled_stability_factor(built, g)
    doubled = g.scaled(k_damping=2.0, k_stiffness=2.0)
    assert sampled_stability_factor(built, doubled) == pytest.approx(factor / 2, rel=5e-3)


def test_check_names_the_flag_for_mujoco_without_a_sample_rate():
    """`oft run --plant mujoco` without --sample-rate: the message names the flag and the key."""
    from oft_control.model.plant_spec import PlantSpec

    with pytest.raises(ConfigError, match=r"--sample-rate 1000.*sample_rate_hz"):
        build_run(RunSpec(plant=PlantSpec(engine="mujoco")))


def test_the_adaptation_stiffness_enters_as_a_held_stiffness():
    """θ̂ = Γ(Y_dᵀq̃ + z) feeds K_Γ = Y_d Γ Y_dᵀ q̃ back: with one joint, Y = [y1, y2] and Γ =
    (γ1, γ2) the loop's eigenvalues are the roots of the closed-form polynomial with K_σσ(z−a)
    + K_Γ(z−a)… i.e. K_σσ replaced by K_σσ + K_Γ, K_Γ = γ1 y1² + γ2 y2² (1e-10)."""
    y, gamma = np.array([[[2.0, -0.5]]]), np.array([3.0, 8.0])
    postures = ArmPostures(np.zeros(1), np.array([[[1 / 0.585]]]), y)
    k_gamma = postures.adaptation_stiffness(gamma)[0]
    assert k_gamma[0, 0] == pytest.approx(3.0 * 4.0 + 8.0 * 0.25)
    eig = np.linalg.eigvals(arm_loop_matrix(postures.inverse_inertia[0], 10.0, 10.0, SIGMA, A, B,
                                            SampledLoop(1e-3), k_gamma))
    roots = closed_form_roots(0.585, 10.0, 10.0 + k_gamma[0, 0] / SIGMA, 1e-3, 0)
    np.testing.assert_allclose(np.sort_complex(eig), np.sort_complex(roots), atol=1e-10)


def test_the_adaptive_loops_bound_against_the_simulator():
    """The whole adaptive law in the loop (`adaptation_bound`, K_Γ and the ξ-integral of ż):
    at a fixed posture (two-link arm held at q = (1.2, 0.3708) rad, Y_d = the gravity columns,
    constant, so the frozen-Y_d loop is exact), exact θ̂(0) = θ, sampled at 1 kHz, started
    1e-3 rad off: Γ at 0.8 g*_Γ decays (max |q̃| over the last 0.5 s of 3 s < 1e-4 rad), at
    1.25 g*_Γ grows (> 1e-3 rad, above the start's 4e-4)."""
    from oft_control.controllers import build_controller
    from oft_control.controllers.stability import adaptation_bound
    from oft_control.simulation import simulate

    built = build_run(RunSpec(trajectory="home", amplitude=1e-6, home=(1.2, 0.3708),
                              theta0_scale=1.0, duration=3.0, q0_offset=(1e-3, -1e-3),
                              sensor=SensorModel(1000.0)))
    g0 = built.setup.oft_gains
    postures = built.postures.with_regressor(built.setup.regressor, built.trajectory)
    bound = adaptation_bound(g0, postures, SampledLoop(1e-3))
    assert 10 < bound.factor < 1e3 and bound.adaptation_share > 0
    tail = {}
    for mult in (0.8, 1.25):
        gains = g0.scaled(adaptation_gain=mult * bound.factor)
        ctrl = build_controller("adaptive_oft", replace(built.setup, oft_gains=gains))
        result = simulate(built.plant, ctrl, built.options)
        err = np.abs(result.tracking_error).max(axis=1)
        tail[mult] = err[result.t > result.t[-1] - 0.5].max()
    assert tail[0.8] < 1e-4 and tail[1.25] > 1e-3


def test_sampled_sizing_lowers_gamma_into_the_adaptive_bound():
    """`margin_sized_gains` with postures that carry the regressor: g*_Γ ≥ the margin g_Γ = 2
    (within the bisection's 1 %), Γ only lowered (never raised), K as without the regressor;
    on a Γ already within the bound nothing changes."""
    from oft_control.controllers.stability import adaptation_bound
    from oft_control.regressor.two_link import TwoLinkRegressor

    built = build_run(RunSpec(duration=2.0, sensor=SensorModel(1000.0)))
    reg, traj = TwoLinkRegressor(), built.trajectory
    theta = reg.true_parameters(built.robot)
    postures = built.postures.with_regressor(reg, traj)
    loop = SampledLoop(1e-3)
    limit, peak = built.robot.effort_limit, built.peak_required_torque
    inertia = np.diag(built.robot.mass_matrix(traj.offset))
    eager = GainSizing(gamma_scale=3000.0)          # Γ 300× the default: beyond the bound
    plain = margin_sized_gains(limit, peak, inertia, theta, eager, loop, built.postures)
    sized = margin_sized_gains(limit, peak, inertia, theta, eager, loop, postures)
    np.testing.assert_array_equal(sized.k_damping, plain.k_damping)
    assert adaptation_bound(plain, postures, loop).factor < 1
    assert adaptation_bound(sized, postures, loop).factor >= 2.0 * 0.99
    assert np.all(sized.adaptation_gain <= plain.adaptation_gain * (1 + 1e-12))
    default = margin_sized_gains(limit, peak, inertia, theta, GainSizing(), loop, postures)
    np.testing.assert_array_equal(default.adaptation_gain, margin_sized_gains(
        limit, peak, inertia, theta, GainSizing(), loop, built.postures).adaptation_gain)


def test_a_gamma_beyond_the_adaptive_bound_is_warned_about_before_the_run(caplog):
    """Two-link arm at 1 kHz, `recommended` gains with Γ given as 2 g*_Γ times the preset's
    (g*_Γ = 0.5): a warning before simulating names the adaptive law's loop, the bound, the
    parameters of its fastest mode and what to change; at 0.5 g*_Γ (g*_Γ = 2) none."""
    from oft_control.controllers.stability import adaptation_bound

    spec = RunSpec(duration=2.0, sensor=SensorModel(sample_rate_hz=1000.0))
    built = build_run(spec)
    gamma = np.asarray(built.controller.gains.adaptation_gain, float)
    postures = built.postures.with_regressor(built.setup.regressor, built.trajectory)
    g_star = adaptation_bound(built.controller.gains, postures, SampledLoop(1e-3)).factor
    with caplog.at_level(logging.WARNING):
        build_run(replace(spec, gains={"adaptation_gain": list(0.5 * g_star * gamma)}))
    assert "adaptive law" not in caplog.text
    with caplog.at_level(logging.WARNING):
        build_run(replace(spec, gains={"adaptation_gain": list(2 * g_star * gamma)}))
    text = caplog.text
    for part in ("adaptive law's loop sampled at 1000 Hz is unstable", "stable up to 0.5×",
                 "carried by the parameters", "--gain adaptation_gain=", "oft tune"):
        assert part in text


def test_the_adaptive_bound_reads_the_models_columns_only():
    """With --adapt-friction viscous on the two-link arm, Γ has 5 + 2 entries; the adaptive
    law's bound reads the model's 5 (the same values) on the model's regressor."""
    from oft_control.experiments.run_spec import (adaptation_gains_of_model,
                                                  model_adaptation_postures)

    built = build_run(RunSpec(duration=1.0, sensor=SensorModel(sample_rate_hz=1000.0),
                              adapt_friction="viscous"))
    full = np.asarray(built.controller.gains.adaptation_gain, float)
    assert full.size == 7
    model = adaptation_gains_of_model(built, built.controller.gains)
    np.testing.assert_array_equal(model.adaptation_gain, full[:5])
    assert model_adaptation_postures(built).regressor.shape[2] == 5


def test_the_bounds_run_on_one_blas_thread_with_the_same_answer():
    """`one_blas_thread`: inside, every BLAS library threadpoolctl sees has 1 thread;
    `arm_stability_bound` on a random 4-joint arm gives exactly
    the factor of the same function run without the limit (`__wrapped__`)."""
    from threadpoolctl import threadpool_info

    from oft_control.blas_threads import one_blas_thread

    threads = one_blas_thread(lambda: [i["num_threads"] for i in threadpool_info()
                                       if i["user_api"] == "blas"])()
    assert threads and set(threads) == {1}
    rng = np.random.default_rng(1)
    r = rng.standard_normal((3, 4, 4))
    m_inv = np.linalg.inv(r @ r.transpose(0, 2, 1) + 0.5 * np.eye(4))
    postures = ArmPostures(np.arange(3.0), m_inv)
    gains = OFTGains(k_damping=np.full(4, 2.0), k_stiffness=np.full(4, 2.0), sigma=SIGMA,
                     filter_pole=np.full(4, A), filter_gain=np.full(4, B),
                     adaptation_gain=np.ones(1), xi=0.2)
    loop = SampledLoop(1e-3)
    limited = arm_stability_bound(gains, postures, loop)
    assert limited.factor == arm_stability_bound.__wrapped__(gains, postures, loop).factor
    assert 0 < limited.factor < 1e6


def test_limited_calls_nest_and_overlap_and_set_the_limit_once(monkeypatch):
    """Calls that nest in one thread or overlap from two (A in, B in, A out, B out) set the
    limit once, when the first one enters, and restore it once, when the last one leaves (with
    one limiter per call, B's exit restored what it had found, A's limit, for the rest of the
    process); in the real libraries, the nested inner call keeps 1 thread for the outer one
    and the counts are back to what they were after it."""
    import threading

    import threadpoolctl
    from threadpoolctl import threadpool_info

    from oft_control.blas_threads import one_blas_thread

    def counts():
        return sorted(i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas")

    before = counts()
    seen = {}

    @one_blas_thread
    def outer():
        seen["inner"] = one_blas_thread(counts)()
        seen["after inner"] = counts()

    outer()
    assert set(seen["inner"]) == set(seen["after inner"]) == {1}
    assert counts() == before
    events = []

    class Recorder:
        def __init__(self, limits):
            events.append(("set", limits))

        def restore_original_limits(self):
            events.append(("restore", None))

    monkeypatch.setattr(threadpoolctl, "threadpool_limits", Recorder)
    a_in, b_in, a_out = (threading.Event() for _ in range(3))

    @one_blas_thread
    def task_a():
        a_in.set()
        b_in.wait(10)

    @one_blas_thread
    def task_b():
        b_in.set()
        a_out.wait(10)
        events.append(("b after a left", None))

    ta = threading.Thread(target=task_a)
    tb = threading.Thread(target=task_b)
    ta.start()
    a_in.wait(10)
    tb.start()
    ta.join(10)
    a_out.set()
    tb.join(10)
    assert events == [("set", 1), ("b after a left", None), ("restore", None)]
