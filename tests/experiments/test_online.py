"""The online controller (`oft_control.experiments.online`): a user's loop driving the Pinocchio
plant through `OnlineController.step` reproduces the sampled-data simulator (``oft run
--sample-rate 1000 --encoder-counts 65536``), bad ticks and readings are refused or held,
snapshot/restore repeats the ticks, and the recorder round-trips through `load_result`."""

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from oft_control import OnlineController, OnlineRecorder, RunSpec, SensorModel, load_result
from oft_control.errors import ConfigError, UsageError
from oft_control.experiments.online import TickError
from oft_control.experiments.run_spec import build_run, simulate_built

ENCODER = SensorModel(sample_rate_hz=1000.0, encoder_counts_per_rev=65536)


def rk4(robot, q, v, tau, h):
    """One RK4 step of the rigid plant with τ held: the user's own integrator (the simulator's
    stage states and combination, written out)."""
    aba, world = pin.aba, pin.Convention.WORLD
    model, data = robot.model, robot.data
    a1 = aba(model, data, q, v, tau, world).copy()
    q2, v2 = q + 0.5 * h * v, v + 0.5 * h * a1
    a2 = aba(model, data, q2, v2, tau, world).copy()
    q3, v3 = q + 0.5 * h * v2, v + 0.5 * h * a2
    a3 = aba(model, data, q3, v3, tau, world).copy()
    q4, v4 = q + h * v3, v + h * a3
    a4 = aba(model, data, q4, v4, tau, world).copy()
    return q + (h / 6) * (v + 2 * v2 + 2 * v3 + v4), v + (h / 6) * (a1 + 2 * a2 + 2 * a3 + a4)


def user_loop(spec, online, quantize_in_loop=False, recorder=None):
    """Drive the spec's plant with `online` at its sample rate; (q at the ticks, τ_cmd)."""
    built = build_run(spec)
    robot, m, h = built.robot, built.options.steps_per_sample, built.options.effective_dt
    period = 1.0 / spec.sensor.sample_rate_hz
    q = built.trajectory.evaluate(0.0).q + np.asarray(spec.q0_offset or 0.0)
    v = np.zeros(robot.nv)
    step = spec.sensor.quantization_step or 0.0

    def read(q):
        return np.round(q / step) * step if quantize_in_loop else q
    online.reset(0.0, read(q))
    qs, taus = [], []
    ticks = int(round(spec.duration / period))
    for j in range(ticks + 1):
        tau = online.step(j * period, read(q)).copy()
        if recorder is not None:
            recorder.record(q_true=q, v_true=v)
        qs.append(q)
        taus.append(online.tau_cmd.copy())
        for _ in range(m):
            q, v = rk4(robot, q, v, tau, h)
    return np.array(qs), np.array(taus), m


@pytest.mark.parametrize("robot", ["two_link", "ur5", "panda"])
def test_the_user_loop_reproduces_oft_run_to_1e_12_rad(robot):
    """max |q_loop − q_oft_run| ≤ 1e-12 rad over 1 s at 1 kHz with a 65536-count encoder (the
    law runs through the kernel's own functions: the figure is 0.0 on this machine), and the
    commanded torques agree to 1e-9 N·m."""
    spec = RunSpec(robot=robot, duration=1.0, sensor=ENCODER)
    sim = simulate_built(build_run(spec))
    q, tau, m = user_loop(spec, OnlineController.from_spec(spec, emulate_sensor=True))
    assert np.abs(q - sim.q[::m]).max() <= 1e-12
    assert np.abs(tau - sim.tau_cmd[::m]).max() <= 1e-9


def test_a_real_encoder_reading_gives_the_same_run_and_precomputed_equals_online():
    """A loop that quantises q itself (emulate_sensor=False: the reading is the encoder's) and a
    precomputed reference give bit-identical torques to the emulated, online run."""
    spec = RunSpec(duration=0.5, sensor=ENCODER, q0_offset=(0.02, -0.01))
    _, ref_tau, _ = user_loop(spec, OnlineController.from_spec(spec, emulate_sensor=True))
    _, own, _ = user_loop(spec, OnlineController.from_spec(spec), quantize_in_loop=True)
    _, pre, _ = user_loop(spec, OnlineController.from_spec(
        spec, emulate_sensor=True, reference="precomputed", horizon=0.3))   # then online
    assert np.array_equal(own, ref_tau) and np.array_equal(pre, ref_tau)


def test_noise_delay_and_substeps_follow_the_simulator():
    """Seeded noise (past one 1024-sample noise block), a 2-sample delay and m = 2 RK4
    substeps per sample (500 Hz, dt 1 ms): max |q_loop − q_sim| ≤ 1e-12 rad."""
    sensor = SensorModel(sample_rate_hz=500.0, encoder_counts_per_rev=4096, noise_std_rad=1e-4,
                         delay_samples=2, seed=3)
    spec = RunSpec(duration=2.2, sensor=sensor, q0_offset=(0.05, -0.03))
    sim = simulate_built(build_run(spec))
    q, _, m = user_loop(spec, OnlineController.from_spec(spec, emulate_sensor=True))
    assert m == 2 and q.shape[0] == 1101
    assert np.abs(q - sim.q[::m]).max() <= 1e-12


WAYPOINTS = str(Path(__file__).resolve().parents[2] / "examples/trajectories/two_link_waypoints.toml")


@pytest.mark.parametrize("change", [{"adapt_friction": "viscous+coulomb"},
                                    {"controller": "oft_fixed_model", "q0_offset": (0.01, 0.02)},
                                    {"trajectory": WAYPOINTS}])
def test_friction_columns_fixed_model_and_a_user_trajectory_follow_the_simulator(change):
    """The adaptive law with friction columns (`FrictionAwareRegressor.along_trajectory_at`),
    the fixed-model OFT (the kernel's non-adaptive branch) and a user's waypoint trajectory
    (a B-spline): max |q_loop − q_sim| ≤ 1e-12 rad."""
    spec = RunSpec(duration=0.5, sensor=ENCODER, **change)
    sim = simulate_built(build_run(spec))
    q, _, m = user_loop(spec, OnlineController.from_spec(spec, emulate_sensor=True))
    assert np.abs(q - sim.q[::m]).max() <= 1e-12


@pytest.fixture
def online():
    spec = RunSpec(duration=1.0, sensor=ENCODER)
    c = OnlineController.from_spec(spec, emulate_sensor=True)
    c.reset(0.0, c.trajectory.evaluate(0.0).q)
    return c


def test_bad_ticks_are_refused(online):
    """Before reset, a repeated t, an early t, a t off the sample lattice and a late tick
    (missed='refuse') raise; the accepted tolerance is T_s/4."""
    q = online.trajectory.evaluate(0.0).q
    with pytest.raises(UsageError, match="before reset"):
        OnlineController.from_spec(RunSpec(duration=1.0, sensor=ENCODER)).step(0.0, q)
    online.step(0.0, q)
    online.step(0.001 + 2e-4, q)                     # 0.2 T_s late: accepted
    for t in (0.001, 0.0025, 0.0015, 0.004, float("nan")):
        with pytest.raises(TickError, match="expected t = 0.002"):
            online.step(t, q)
    assert online.next_time == pytest.approx(0.002)
    with pytest.raises(ConfigError, match="whole number"):
        online.reset(0.0005, q)
    with pytest.raises(ConfigError, match=r"shape \(3,\)"):
        online.step(0.002, np.zeros(3))


def test_a_late_tick_with_hold_runs_the_missed_samples_on_the_held_reading():
    """missed='hold': a tick two periods late gives the τ of a loop that fed the previous
    reading at the missed instant (bit for bit), and says missed = 1."""
    spec = RunSpec(duration=1.0, sensor=ENCODER)
    a, b = (OnlineController.from_spec(spec, missed="hold") for _ in range(2))
    qs = a.trajectory.evaluate(np.arange(6) * 1e-3).q + 1e-3
    for c in (a, b):
        c.reset(0.0, qs[0])
        c.step(0.0, qs[0])
        c.step(0.001, qs[1])
    b.step(0.002, qs[1])                             # the held reading at the missed tick
    assert np.array_equal(a.step(0.003, qs[3]), b.step(0.003, qs[3]))
    assert a.status.missed == 1 and b.status.missed == 0


@pytest.mark.parametrize("bad", [np.nan, np.inf, 10.0])
def test_a_bad_reading_holds_the_previous_one_and_never_gives_nan(bad):
    """A NaN, infinite or out-of-limit reading: reading_ok is False, τ is finite and within
    τ_max, and equals the τ of a loop that fed the previous reading."""
    spec = RunSpec(duration=1.0, sensor=ENCODER)
    a, b = OnlineController.from_spec(spec), OnlineController.from_spec(spec)
    q0 = a.trajectory.evaluate(0.0).q + 0.01
    for c in (a, b):
        c.reset(0.0, q0)
        c.step(0.0, q0)
    bad_q = q0.copy()
    bad_q[1] = bad
    tau = a.step(0.001, bad_q)
    assert not a.status.reading_ok and b.step(0.001, q0) is not None
    assert np.isfinite(tau).all() and (np.abs(tau) <= a.limit).all()
    assert np.array_equal(tau, b.tau_applied) and np.array_equal(a.reading, q0)
    assert a.step(0.002, q0) is not None and a.status.reading_ok


def test_a_state_that_blows_up_gives_zero_torque_and_a_flag():
    """Γ = 1e308 and a 1.5 rad error: θ̂ overflows (τ_cmd = (−inf, nan)); the returned τ is 0,
    never NaN, diverged is set and further ticks are refused until reset."""
    spec = RunSpec(duration=1.0, sensor=ENCODER, gains={"adaptation_gain": 1e308})
    c = OnlineController.from_spec(spec)
    q0 = c.trajectory.evaluate(0.0).q
    c.reset(0.0, q0)
    assert np.isfinite(c.step(0.0, q0)).all() and not c.status.diverged
    tau = c.step(0.001, q0 + 1.5)
    assert not np.isfinite(c.tau_cmd).all()
    assert c.status.diverged and np.array_equal(tau, np.zeros(2))
    with pytest.raises(TickError, match="reset"):
        c.step(0.002, q0)
    c.reset(0.0, q0)
    assert np.isfinite(c.step(0.0, q0)).all()


def test_controllers_sensors_and_settings_it_cannot_run_are_refused():
    """A PD baseline (no compiled law), a continuous-time sensor and out-of-range settings
    give a ConfigError naming the setting."""
    with pytest.raises(ConfigError, match="adaptive_oft"):
        OnlineController.from_spec(RunSpec(controller="pd_fd", sensor=ENCODER, duration=1.0))
    with pytest.raises(ConfigError, match="sample rate"):
        OnlineController.from_spec(RunSpec(duration=1.0))
    spec = RunSpec(duration=1.0, sensor=ENCODER)
    for kwargs, match in (({"reference": "grid"}, "reference = 'grid'"),
                          ({"missed": "skip"}, "missed = 'skip'"),
                          ({"clock_tolerance": 1e-3}, "clock_tolerance"),
                          ({"reading_margin": -1.0}, "reading_margin"),
                          ({"reference": "precomputed", "horizon": 1e9}, "GiB")):
        with pytest.raises(ConfigError, match=match):
            OnlineController(build_run(spec).controller, build_run(spec).options, [150, 15],
                             **kwargs)


def test_snapshot_and_restore_repeat_the_ticks_bit_for_bit():
    """With seeded noise and a delay (whose generator and delay line are part of the state),
    the ticks after restore(snapshot) equal the first ones exactly, θ̂ and z included."""
    sensor = SensorModel(sample_rate_hz=1000.0, noise_std_rad=1e-4, delay_samples=1, seed=7)
    c = OnlineController.from_spec(RunSpec(duration=1.0, sensor=sensor), emulate_sensor=True)
    qs = c.trajectory.evaluate(np.arange(80) * 1e-3).q + 2e-3
    c.reset(0.0, qs[0])
    for j in range(30):
        c.step(j * 1e-3, qs[j])
    snap = c.snapshot()

    def ticks():
        return [np.concatenate([c.step(j * 1e-3, qs[j]), c.theta_hat, c.state])
                for j in range(30, 80)]
    first = ticks()
    c.restore(snap)
    assert np.array_equal(np.array(ticks()), np.array(first))
    assert not c.state.flags.writeable and not c.theta_hat.flags.writeable


def test_the_recorder_round_trips_and_matches_the_simulator(tmp_path):
    """The recorded loop saved and loaded: arrays and metrics survive `load_result`, and θ̂,
    τ and z at the ticks equal the simulator's log of the same run (to 1e-12)."""
    spec = RunSpec(duration=0.3, sensor=ENCODER, q0_offset=(0.02, -0.01))
    sim = simulate_built(build_run(spec))
    online = OnlineController.from_spec(spec, emulate_sensor=True)
    rec = OnlineRecorder(online, capacity=16)              # grows while recording
    user_loop(spec, online, recorder=rec)
    folder = rec.save(tmp_path / "loop")
    back = load_result(folder)
    res = rec.result()
    for name in ("t", "q", "v", "tau_cmd", "tau_applied", "theta_hat", "controller_state",
                 "filter_output", "q_desired"):
        assert np.array_equal(getattr(back, name), getattr(res, name)), name
    assert back.config["robot"]["name"] == "two_link" and back.config["source"] == "online"
    assert back.metrics()["final_error_rad"] == res.metrics()["final_error_rad"]
    for name in ("q", "theta_hat", "tau_cmd", "tau_applied", "controller_state",
                 "filter_output", "q_desired"):
        assert np.abs(getattr(back, name) - getattr(sim, name)).max() <= 1e-12, name
    with pytest.raises(ConfigError, match="theta_true"):
        rec.result(theta_true=[1.0])


def test_along_trajectory_at_is_the_row_of_the_simulators_grid(closed_form, two_link):
    """`Regressor.along_trajectory_at(trajectory, i, h)` equals row i of `along_trajectory` on
    the grid linspace(0, 200 h, 201) exactly (the same floats) for the closed-form and the
    base-parameter regressor, and to 1e-15 relative for the friction-aware one (its columns
    come from a one-point trajectory evaluation)."""
    from oft_control import BaseParameterRegressor, FrictionAwareRegressor
    from oft_control.trajectory import paper_trajectory
    traj = paper_trajectory("T1")
    base = BaseParameterRegressor(two_link)
    grid = np.linspace(0.0, 0.1, 201)
    for reg, tol in ((closed_form, 0.0), (base, 0.0), (FrictionAwareRegressor(base), 1e-15)):
        y, y_dot = reg.along_trajectory(traj, grid)
        for i in (0, 37, 200):
            s, yi, ydi = reg.along_trajectory_at(traj, i, grid[1])
            assert np.array_equal(s.q, traj.evaluate(grid).q[i])
            assert np.abs(yi - y[i]).max() <= tol * np.abs(y[i]).max()
            assert np.abs(ydi - y_dot[i]).max() <= tol * np.abs(y_dot[i]).max()
