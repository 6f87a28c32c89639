"""Tests of the simulation core: regression figures, backends, sampled data, oracle path."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from oft_control import (AdaptiveOFT, ConfigError, Controller, FixedModelOFT, OracleController,
                         ReferenceSample, SimulationOptions, TwoLinkRegressor, load_robot,
                         paper_trajectory, simulate, two_link_preset)
from oft_control.experiments.run_spec import RunSpec, build_run
from oft_control.simulation.sensor import SensorModel


@pytest.fixture(scope="module")
def arm():
    robot = load_robot("two_link")
    reg = TwoLinkRegressor()
    return robot, reg, paper_trajectory("T1"), reg.true_parameters(robot)


def adaptive(arm, scale=0.8, **gain_factors):
    robot, reg, traj, theta = arm
    gains = two_link_preset("recommended")
    if gain_factors:
        gains = gains.scaled(**gain_factors)
    return AdaptiveOFT(reg, traj, gains, scale * theta)


# --- regression: the figures of the original implementation (per-step numpy RK4) ------------

def test_default_run_reproduces_the_reference_figures():
    """Default run (recommended, θ̂(0) = 0.8 θ, T1, 20 s, 1 ms): the figures of the original
    simulator — final error 4.197189947595e-4 rad, settling 2.839 s, peak applied torque
    (85.28081226323, 9.375882607083) N·m, never clipped — to 1e-9."""
    built = build_run(RunSpec())
    r = simulate(built.robot, built.controller, replace(built.options, backend="numba"),
                 built.regressor)
    m = r.metrics()
    assert r.config["simulation"]["backend"] == "numba"
    assert m["status"] == "ok"
    assert m["final_error_rad"] == pytest.approx(4.197189947595e-4, abs=1e-9)
    assert m["settling_time_s"] == pytest.approx(2.839, abs=1e-9)
    assert m["peak_torque_applied_Nm"] == pytest.approx([85.28081226323, 9.375882607083], abs=1e-9)
    assert m["saturated_fraction"] == 0.0
    # the end state of the original run (q, v at t = 20 s)
    assert r.q[-1] == pytest.approx([1.24240031, 0.42584855], abs=1e-8)
    assert r.v[-1] == pytest.approx([-0.35043926, 0.17485171], abs=1e-8)


@pytest.mark.parametrize("kind", ["adaptive", "fixed"])
def test_numba_and_numpy_backends_agree(arm, kind):
    """The compiled kernel and the controllers' own evaluate give the same 3 s run to 1e-11
    (only the order of the small matrix-vector sums differs), from a 0.1 rad offset."""
    robot, reg, traj, theta = arm
    c = (adaptive(arm, 0.0) if kind == "adaptive" else
         FixedModelOFT(reg, traj, two_link_preset("recommended"), 0.9 * theta))
    opts = SimulationOptions(duration=3.0, q0_offset=(0.1, -0.05))
    a = simulate(robot, c, replace(opts, backend="numba"))
    b = simulate(robot, c, replace(opts, backend="numpy"))
    assert (a.config["simulation"]["backend"], b.config["simulation"]["backend"]) == ("numba", "numpy")
    for name in ("q", "v", "controller_state", "tau_cmd", "tau_applied", "theta_hat"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-11)


def test_numpy_backend_matches_rk4_written_out(arm):
    """One RK4 step of the numpy backend equals the textbook formula evaluated by hand with
    pin.aba and the controller's evaluate (to 1e-15)."""
    import pinocchio as pin
    robot, reg, traj, theta = arm
    c = adaptive(arm)
    h = 1e-3
    r = simulate(robot, c, SimulationOptions(duration=h, dt=h, q0_offset=(0.05, 0.02),
                                             backend="numpy"))
    ref = c.reference(np.array([0.0, h / 2, h]))
    rows = [ref.row(i) for i in range(3)]
    lim = robot.effort_limit

    def f(i, q, v, z):
        tau, zd = c.evaluate(rows[i], q, z)
        a = pin.aba(robot.model, robot.data, q, v, np.clip(tau, -lim, lim), pin.Convention.WORLD)
        return v, a, zd
    q = ref.q[0] + np.array([0.05, 0.02])
    v = np.zeros(2)
    z = c.initial_state(rows[0], q)
    k1 = f(0, q, v, z)
    k2 = f(1, q + h / 2 * k1[0], v + h / 2 * k1[1], z + h / 2 * k1[2])
    k3 = f(1, q + h / 2 * k2[0], v + h / 2 * k2[1], z + h / 2 * k2[2])
    k4 = f(2, q + h * k3[0], v + h * k3[1], z + h * k3[2])
    expected = [x + h / 6 * (a + 2 * b + 2 * cc + d) for x, a, b, cc, d in
                zip((q, v, z), k1, k2, k3, k4)]
    np.testing.assert_allclose(r.q[-1], expected[0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(r.v[-1], expected[1], rtol=0, atol=1e-13)
    np.testing.assert_allclose(r.controller_state[-1], expected[2], rtol=0, atol=1e-15)


# --- logging --------------------------------------------------------------------------------

@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_decimated_log_is_the_full_log_subsampled(arm, backend):
    """log_every = 7 keeps steps 0, 7, 14, … and the last one; the values equal the full-rate
    run's at those steps exactly (1 s run, 1000 steps → 144 rows)."""
    robot = arm[0]
    c = adaptive(arm)
    full = simulate(robot, c, SimulationOptions(duration=1.0, backend=backend))
    dec = simulate(robot, c, SimulationOptions(duration=1.0, log_every=7, backend=backend))
    keep = np.r_[np.arange(0, 1001, 7), 1000]
    assert len(dec.t) == len(keep) == 144
    np.testing.assert_array_equal(dec.t, full.t[keep])
    for name in ("q", "v", "controller_state", "tau_cmd", "theta_hat"):
        np.testing.assert_array_equal(getattr(dec, name), getattr(full, name)[keep])


def test_divergence_stops_the_run_with_a_message(arm):
    """With τ_max = (1, 1) N·m the arm falls under gravity (g(q_d(0)) ≈ (61, 12) N·m); with an
    error bound of 0.5 rad both backends stop at the same step, log NaN torque in the last
    row and say why."""
    robot = arm[0].with_effort_limit([1.0, 1.0])
    stops = []
    for backend in ["numba", "numpy"]:
        r = simulate(robot, adaptive(arm), SimulationOptions(duration=2.0, error_bound=0.5,
                                                             backend=backend))
        assert r.status == "diverged" and "exceeds the bound" in r.message
        assert np.isnan(r.tau_cmd[-1]).all() and np.isfinite(r.q[-1]).all()
        assert np.abs(r.q_desired[-1] - r.q[-1]).max() > 0.5
        assert np.abs(r.q_desired[-2] - r.q[-2]).max() <= 0.5
        stops.append(r.t[-1])
    assert 0.0 < stops[0] < 2.0 and len(set(stops)) == 1


# --- options --------------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, words", [
    ({"log_every": 0}, "log_every"),
    ({"backend": "fortran"}, "backend"),
    ({"duration": 1.0, "dt": 3e-4}, "whole number of steps"),
    ({"q0_offset": (0.1,)}, "q0_offset"),
    ({"sensor": "1kHz"}, "SensorModel"),
])
def test_bad_options_are_rejected_by_name(kwargs, words):
    with pytest.raises(ConfigError, match=words):
        SimulationOptions(**kwargs).validated(2)


def test_effective_step_divides_the_sample_period():
    """300 Hz with dt = 1 ms: T_s = 3.333 ms is cut into m = 4 steps of 0.8333 ms; 1 kHz with
    dt = 1 ms keeps the step (m = 1); 250 Hz with dt = 1 ms gives m = 4 exactly."""
    o = SimulationOptions(duration=1.0, sensor=SensorModel(sample_rate_hz=300.0))
    assert o.steps_per_sample == 4 and o.effective_dt == pytest.approx(1 / 1200, rel=1e-15)
    assert o.validated(2).num_steps == 1200
    assert SimulationOptions(sensor=SensorModel(sample_rate_hz=1000.0)).steps_per_sample == 1
    assert SimulationOptions(sensor=SensorModel(sample_rate_hz=250.0)).steps_per_sample == 4


def test_numba_backend_refuses_a_controller_it_does_not_implement(arm):
    with pytest.raises(ConfigError, match="backend 'numba'"):
        simulate(arm[0], VelocityPD(arm[2]), SimulationOptions(duration=0.01, backend="numba"))


# --- sampled data ---------------------------------------------------------------------------

class Recorder(Controller):
    """τ = g-free PD on the measurement; ż = q_meas (so z integrates the held measurement).

    Records every (grid index, q_meas) it is evaluated with.
    """

    name = "recorder"

    def __init__(self, trajectory, kp=(400.0, 40.0)):
        self.trajectory = trajectory
        self.kp = np.asarray(kp)
        self.calls: list[np.ndarray] = []
        self.times: list[float] = []

    @property
    def state_size(self):
        return 2

    def initial_state(self, ref0, q_meas0):
        return np.zeros(2)

    def evaluate(self, ref, q_meas, z):
        self.calls.append(np.array(q_meas, copy=True))
        self.times.append(float(ref.t))
        return self.kp * (ref.q - q_meas), np.array(q_meas, copy=True)


@pytest.mark.parametrize("delay", [0, 2])
def test_sampled_measurement_is_quantized_noisy_delayed_and_held(arm, delay):
    """1 kHz, dt = 0.25 ms (m = 4), 4096 counts/rev, noise 1e-3 rad (seed 7), delay d:
    τ is constant over each sample period and changes only at sample instants; the controller
    is evaluated at every RK4 stage with y_{j−d} = Q(q(t_{j−d})) + n_{j−d}, where
    n = 1e-3·default_rng(7).standard_normal; and z(t_{j+1}) − z(t_j) = T_s·y_{j−d} (RK4 is exact
    for a constant derivative)."""
    robot = arm[0]
    sensor = SensorModel(sample_rate_hz=1000.0, encoder_counts_per_rev=4096, noise_std_rad=1e-3,
                         delay_samples=delay, seed=7)
    c = Recorder(arm[2])
    r = simulate(robot, c, SimulationOptions(duration=0.05, dt=2.5e-4, sensor=sensor))
    m, n_samples = 4, 50
    step = 2 * np.pi / 4096
    q_at_samples = r.q[::m]                               # true q at t_j, j = 0…50
    noise = 1e-3 * np.random.default_rng(7).standard_normal((n_samples + 1, 2))
    y = np.round(q_at_samples / step) * step + noise
    used = np.array([y[max(j - delay, 0)] for j in range(n_samples + 1)])
    calls = np.array(c.calls)                             # 4 evaluations per step, 1 at the end
    assert calls.shape == (4 * 200 + 1, 2)
    per_sample = calls[:-1].reshape(n_samples, 4 * m, 2)  # 16 evaluations per sample period
    np.testing.assert_allclose(per_sample, np.broadcast_to(used[:-1, None], per_sample.shape),
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(calls[-1], used[-1], rtol=0, atol=1e-15)
    tau = r.tau_cmd[:-1].reshape(n_samples, m, 2)
    assert np.all(tau == tau[:, :1])                      # zero-order hold
    assert not np.all(tau[1:, 0] == tau[:-1, 0])          # … which does change at samples
    np.testing.assert_allclose(np.diff(r.controller_state[::m], axis=0), 1e-3 * used[:-1],
                               rtol=1e-12, atol=1e-16)


@pytest.mark.parametrize("hold", [True, False])
def test_reference_is_sampled_with_the_measurement(arm, hold):
    """hold_reference=True: all 8 evaluations of a 500 Hz period (m = 2) see the reference of
    the sample instant t_j; False: they see the RK4 stage times t_k, t_k + h/2 (twice), t_k + h."""
    c = Recorder(arm[2])
    simulate(arm[0], c, SimulationOptions(duration=0.02, sensor=SensorModel(sample_rate_hz=500.0),
                                          hold_reference=hold))
    times = np.array(c.times[:-1]).reshape(10, 2, 4)       # sample, step, stage
    t_j = 2e-3 * np.arange(10)
    if hold:
        np.testing.assert_allclose(times, np.broadcast_to(t_j[:, None, None], times.shape),
                                   atol=1e-15)
    else:
        stage = np.array([0.0, 0.5e-3, 0.5e-3, 1e-3])
        want = t_j[:, None, None] + 1e-3 * np.arange(2)[None, :, None] + stage[None, None, :]
        np.testing.assert_allclose(times, want, atol=1e-15)


@pytest.mark.parametrize("hold", [True, False])
def test_sampled_backends_agree(arm, hold):
    """Sampled mode (500 Hz, dt = 1 ms → m = 2, 2^16 counts, noise 2e-4 rad, delay 1): the
    compiled kernel and the numpy backend give the same 2 s run (to 1e-10 rad)."""
    robot = arm[0]
    sensor = SensorModel(sample_rate_hz=500.0, encoder_counts_per_rev=2 ** 16,
                         noise_std_rad=2e-4, delay_samples=1, seed=3)
    opts = SimulationOptions(duration=2.0, q0_offset=(0.05, 0.0), sensor=sensor,
                             hold_reference=hold)
    a = simulate(robot, adaptive(arm), replace(opts, backend="numba"))
    b = simulate(robot, adaptive(arm), replace(opts, backend="numpy"))
    for name in ("q", "v", "controller_state", "tau_cmd", "theta_hat"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-10)
    assert a.config["simulation"]["sensor"]["sample_rate_hz"] == 500.0


def test_sampling_at_1khz_costs_little_tracking(arm):
    """Recommended gains, 6 s, 1 kHz ZOH with a 16-bit encoder: the digital-controller model
    (reference held with the measurement) settles like continuous time (2.839 s, final error
    6.3e-4 vs 6.0e-4 rad); holding only the measurement biases the filter (final error
    1.8e-3 rad, not settled) — the figures quoted in the docstring of AdaptiveOFT."""
    sensor = SensorModel(sample_rate_hz=1000.0, encoder_counts_per_rev=2 ** 16)
    held = simulate(arm[0], adaptive(arm), SimulationOptions(duration=6.0, sensor=sensor)).metrics()
    mixed = simulate(arm[0], adaptive(arm), SimulationOptions(
        duration=6.0, sensor=sensor, hold_reference=False)).metrics()
    assert held["status"] == "ok" and held["final_error_rad"] < 7e-4
    assert held["settling_time_s"] == pytest.approx(2.839, abs=0.01)
    assert mixed["final_error_rad"] > 1.5e-3 and mixed["settling_time_s"] is None


# --- oracle controllers ----------------------------------------------------------------------

class VelocityPD(OracleController):
    """A tiny oracle: τ = K_p q̃ + K_d (q̇_d − v) with the true v; records the v it is given."""

    name = "velocity_pd_oracle"

    def __init__(self, trajectory, kp=(2000.0, 200.0), kd=(300.0, 30.0)):
        self.trajectory = trajectory
        self.kp, self.kd = np.asarray(kp), np.asarray(kd)
        self.seen_v: list[np.ndarray] = []

    @property
    def state_size(self):
        return 0

    def initial_state(self, ref0, q_meas0):
        return np.zeros(0)

    def evaluate_with_velocity(self, ref, q_meas, v, z):
        self.seen_v.append(np.array(v, copy=True))
        return self.kp * (ref.q - q_meas) + self.kd * (ref.qd - v), np.zeros(0)


def test_oracle_controller_gets_the_true_velocity(arm):
    """simulate() runs an OracleController through evaluate_with_velocity: at every step start
    the v it receives is the plant's logged v exactly (0.2 s run, continuous time)."""
    c = VelocityPD(arm[2])
    r = simulate(arm[0], c, SimulationOptions(duration=0.2))
    seen = np.array(c.seen_v)
    assert seen.shape == (4 * 200 + 1, 2)
    np.testing.assert_array_equal(seen[0:-1:4], r.v[:-1])
    np.testing.assert_array_equal(seen[-1], r.v[-1])
    assert np.abs(r.v).max() > 0.01                       # the arm moved: a real check
    assert r.config["simulation"]["backend"] == "numpy"


def test_oracle_in_sampled_mode_gets_the_held_true_velocity(arm):
    """Sampled at 500 Hz (m = 2 steps of 1 ms), the oracle's v is the true v at the sample
    instant, held for the 8 evaluations of the period."""
    c = VelocityPD(arm[2])
    r = simulate(arm[0], c, SimulationOptions(duration=0.1, sensor=SensorModel(sample_rate_hz=500.0)))
    seen = np.array(c.seen_v[:-1]).reshape(50, 8, 2)
    np.testing.assert_array_equal(seen, np.broadcast_to(r.v[:-1:2, None], seen.shape))


def test_output_feedback_controller_is_never_given_the_velocity(arm):
    """A plain Controller is called as evaluate(ref, q_meas, z): three arguments, no v."""
    class Strict(Recorder):
        def evaluate(self, ref, q_meas, z, *extra):
            assert not extra
            assert isinstance(ref, ReferenceSample)
            return super().evaluate(ref, q_meas, z)
    r = simulate(arm[0], Strict(arm[2]), SimulationOptions(duration=0.01))
    assert r.status == "ok"


class FiniteDifferencePD(Controller):
    """τ_j = K_p (q_d − y_j) + K_d (q̇_d − (y_j − y_{j−1})/T_s); z = y_{j−1} (post_sample)."""

    name = "fd_pd_test"

    def __init__(self, trajectory, period, kp=(3000.0, 300.0), kd=(100.0, 10.0)):
        self.trajectory, self.period = trajectory, period
        self.kp, self.kd = np.asarray(kp), np.asarray(kd)

    @property
    def state_size(self):
        return 2

    def initial_state(self, ref0, q_meas0):
        return np.array(q_meas0, float)

    def evaluate(self, ref, q_meas, z):
        v_hat = (q_meas - z) / self.period
        return self.kp * (ref.q - q_meas) + self.kd * (ref.qd - v_hat), np.zeros_like(z)

    def post_sample(self, ref, q_meas, z):
        return np.array(q_meas, float)


def test_post_sample_gives_a_finite_difference_memory(arm):
    """A finite-difference PD keeps y_{j−1} through post_sample: at every sample instant of a
    500 Hz run (m = 2) τ_j = K_p(q_d − y_j) + K_d(q̇_d − (y_j − y_{j−1})/T_s), with y = Q(q)
    for 2^12 counts, recomputed from the logged true q (to 1e-9 N·m)."""
    sensor = SensorModel(sample_rate_hz=500.0, encoder_counts_per_rev=2 ** 12)
    c = FiniteDifferencePD(arm[2], 1 / 500)
    r = simulate(arm[0], c, SimulationOptions(duration=0.2, q0_offset=(0.01, 0.0), sensor=sensor))
    step = 2 * np.pi / 2 ** 12
    y = np.round(r.q[::2] / step) * step
    y_prev = np.vstack([y[:1], y[:-1]])
    want = c.kp * (r.q_desired[::2] - y) + c.kd * (r.qd_desired[::2] - (y - y_prev) * 500)
    np.testing.assert_allclose(r.tau_cmd[::2], want, rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.controller_state[::2], y, rtol=0, atol=1e-15)
    assert np.abs(np.diff(y, axis=0)).max() > 0          # the reading changed: a real check


def test_sampled_result_saves_and_loads(arm, tmp_path):
    """A sampled run with numpy-array options saves (JSON-ready configuration: sensor as a
    dict, vectors as lists) and loads back with identical arrays."""
    from oft_control import load_result, save_result
    sensor = SensorModel(sample_rate_hz=300.0, encoder_counts_per_rev=2 ** 16)
    r = simulate(arm[0], adaptive(arm), SimulationOptions(
        duration=0.1, q0_offset=np.array([0.01, -0.02]), sensor=sensor, log_every=3))
    back = load_result(save_result(r, tmp_path / "run"))
    sim = back.config["simulation"]
    assert sim["sensor"]["sample_rate_hz"] == 300.0 and sim["q0_offset"] == [0.01, -0.02]
    assert sim["steps_per_sample"] == 4 and sim["dt_effective"] == pytest.approx(1 / 1200)
    np.testing.assert_array_equal(back.q, r.q)
    np.testing.assert_array_equal(back.t, r.t)



def test_kernel_work_row_layout_is_defined_once_with_the_right_sizes():
    """The work row (one definition, read by the kernel through its int array) has, for
    n = 2, nz = 7, p = 5, delay d = 1: q v (2 each), z zs (7), τ (2), a₁…a₃ (6), ż₁…ż₄ (28),
    held reading (2), delay line (2·2), q̃ tanh ϑ tanh σq̃ (2 each), θ̂ (5), scratch τ (2),
    three flags: 76 columns in all."""
    from oft_control.simulation import kernels
    sizes = [2, 2, 7, 7, 2, 6, 28, 2, 4, 2, 2, 2, 5, 2, 1, 1, 1]
    np.testing.assert_array_equal(kernels.work_offsets(2, 7, 5, 1),
                                  np.concatenate([[0], np.cumsum(sizes)]))
    assert kernels.work_offsets(2, 7, 5, 1)[-1] == 76
    assert list(kernels.log_offsets(2, 7)) == [0, 2, 4, 11, 13, 15, 17]


def test_a_step_too_coarse_for_the_filter_is_refused(arm):
    """dt = 0.25 s with the filter pole A = 30 1/s: rate × dt = 7.5 > 2.5, refused with the
    largest step that would do (2.5/30 = 0.0833 s) instead of an 'ok' run 1.5 rad off."""
    with pytest.raises(ConfigError, match=r"dt = 0.25 s is too coarse .* dt ≤ 0.0833 s"):
        simulate(arm[0], adaptive(arm), SimulationOptions(duration=1.0, dt=0.25))


def test_a_blown_up_command_is_not_ok(arm):
    """Γ = 1e300: θ̂ ≈ 1e295 and |τ_cmd| ≈ 1e300 N·m (finite!) — the run ends 'diverged' and the
    message says the command exceeded 1000 × the limit, not 'ok' with a settling time."""
    robot, reg, traj, theta = arm
    gains = two_link_preset("recommended").with_values(adaptation_gain=1e300)
    r = simulate(robot, AdaptiveOFT(reg, traj, gains, 0.8 * theta),
                 SimulationOptions(duration=0.2))
    assert r.status == "diverged" and "× the limit" in r.message
    assert r.metrics()["settling_time_s"] is None


def test_memory_is_bounded_before_the_run(arm):
    """100 000 s at 1 ms would log ≈ 149 GiB: refused up front with the figure and the limit;
    a delay longer than the run is refused too."""
    with pytest.raises(ConfigError, match=r"≈ [\d.]+ GiB .* the limit is 4 GiB"):
        simulate(arm[0], adaptive(arm), SimulationOptions(duration=1e5))
    with pytest.raises(ConfigError, match="delay_samples = 5000 is not shorter than the run"):
        SimulationOptions(duration=1.0, sensor=SensorModel(sample_rate_hz=1000.0,
                                                          delay_samples=5000)).validated(2)
