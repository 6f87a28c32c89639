"""Tests of batched simulation: members equal their single runs, streaming metrics, memory."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from oft_control import (AdaptiveOFT, ConfigError, FixedModelOFT, SimulationOptions,
                         TwoLinkRegressor, compute_metrics, load_robot, paper_trajectory,
                         simulate, two_link_preset)
from oft_control.simulation.batch import simulate_batch, stack_controllers
from oft_control.simulation.sensor import SensorModel
from oft_control.trajectory import PAPER_TRAJECTORIES

BACKENDS = ["numba", "numpy"]
FIELDS = ("q", "v", "controller_state", "tau_cmd", "tau_applied", "theta_hat", "filter_output")


@pytest.fixture(scope="module")
def arm():
    robot = load_robot("two_link")
    reg = TwoLinkRegressor()
    return robot, reg, paper_trajectory("T1"), reg.true_parameters(robot)


def members(arm, count=3):
    """Controllers differing in gains and θ̂(0), options in q0 offset and noise seed."""
    robot, reg, traj, theta = arm
    g = two_link_preset("recommended")
    ctrls = [AdaptiveOFT(reg, traj, g.scaled(k_damping=1 + 0.2 * b, adaptation_gain=1 - 0.2 * b),
                         (0.5 + 0.2 * b) * theta) for b in range(count)]
    sensor = SensorModel(sample_rate_hz=1000.0, encoder_counts_per_rev=2 ** 14,
                         noise_std_rad=1e-4, delay_samples=1)
    opts = [SimulationOptions(duration=2.0, q0_offset=(0.05 * b, -0.03 * b),
                              sensor=replace(sensor, seed=100 + b)) for b in range(count)]
    return ctrls, opts


@pytest.mark.parametrize("backend", BACKENDS)
def test_members_equal_their_single_runs(arm, backend):
    """Three members (gains, θ̂(0), q0 offset, noise seed differ; 1 kHz, 2^14 counts, delay 1)
    of a 2 s batch through abaInParallel equal three separate simulate() runs to 1e-12 (the
    numba backend: bit for bit)."""
    robot = arm[0]
    ctrls, opts = members(arm)
    opts = [replace(o, backend=backend) for o in opts]
    batch = simulate_batch(robot, ctrls, opts, threads=2)
    assert batch.backend == backend and len(batch) == 3
    for b in range(3):
        alone = simulate(robot, ctrls[b], opts[b])
        got = batch.member(b)
        np.testing.assert_array_equal(got.t, alone.t)
        for name in FIELDS:
            tol = 0 if backend == "numba" else 1e-12
            np.testing.assert_allclose(getattr(got, name), getattr(alone, name), rtol=0, atol=tol,
                                       err_msg=f"member {b} {name}")
        want, got_m = compute_metrics(alone), batch.metrics[b]     # sampled-mode streaming
        for key in ("final_error_rad", "rms_error_rad", "saturated_fraction"):
            assert got_m[key] == pytest.approx(want[key], rel=1e-12, abs=1e-15), key
        np.testing.assert_allclose(got_m["peak_torque_cmd_Nm"], want["peak_torque_cmd_Nm"],
                                   rtol=1e-12)
    # the members really differ (the test would not notice a broadcast bug otherwise)
    assert np.abs(batch.member(0).q - batch.member(2).q).max() > 1e-3


@pytest.mark.parametrize("backend", BACKENDS)
def test_streaming_metrics_equal_compute_metrics(arm, backend):
    """The full-rate metrics accumulated in the loop equal compute_metrics() of each member's
    full-rate single run (final error, settling, rms, peaks, clipping) — even when the log is
    not kept. 6 s continuous-time runs (5 s on the slower numpy backend: a run settles only
    if it then stays below 1e-3 rad for the final 2 s), one member started
    0.2 rad off so it clips."""
    robot, reg, traj, theta = arm
    duration = 6.0 if backend == "numba" else 5.0
    g = two_link_preset("recommended")
    ctrls = [AdaptiveOFT(reg, traj, g, s * theta) for s in (0.8, 0.0, 1.0)]
    opts = [SimulationOptions(duration=duration, q0_offset=off, backend=backend)
            for off in [None, (0.2, 0.0), (0.0, 0.01)]]
    batch = simulate_batch(robot, ctrls, opts, keep_log=False)
    for b in range(3):
        want = compute_metrics(simulate(robot, ctrls[b], opts[b]))
        got = batch.metrics[b]
        assert set(got) == set(want)
        for key in ("final_error_rad", "rms_error_rad", "max_error_after_5s_rad",
                    "saturated_fraction", "saturated_time_s", "duration_s"):
            if want[key] is None:
                assert got[key] is None, key
            else:
                assert got[key] == pytest.approx(want[key], rel=1e-12, abs=1e-15), key
        assert got["settling_time_s"] == want["settling_time_s"]
        np.testing.assert_allclose(got["peak_torque_cmd_Nm"], want["peak_torque_cmd_Nm"], rtol=1e-12)
        np.testing.assert_allclose(got["peak_torque_applied_Nm"], want["peak_torque_applied_Nm"],
                                   rtol=1e-12)
        np.testing.assert_allclose(got["theta_hat_final"], want["theta_hat_final"], rtol=1e-12)
    assert batch.metrics[1]["saturated_fraction"] > 0          # one member did clip
    assert batch.metrics[0]["settling_time_s"] is not None     # one member did settle
    # keep_log=False: only the first and the last step are kept
    assert batch.raw.q.shape[0] == 3 and list(batch.member(0).t) == [0.0, duration]


def test_log_memory_is_bounded_by_log_every(arm):
    """A 2 s batch with log_every = 100 holds 2000 // 100 + 2 = 22 rows per member, not 2001."""
    robot = arm[0]
    ctrls, _ = members(arm, 2)
    batch = simulate_batch(robot, ctrls, SimulationOptions(duration=2.0, log_every=100))
    assert batch.raw.q.shape == (22, 2, 2)
    assert len(batch.member(1).t) == 21 and batch.member(1).t[1] == pytest.approx(0.1)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_diverging_member_does_not_disturb_the_others(arm, backend):
    """Member 1 is started 1.2 rad off with an error bound of 1 rad: it stops at t = 0 as
    diverged (like its single run), members 0 and 2 equal their single runs."""
    robot = arm[0]
    ctrls, _ = members(arm)
    opts = [SimulationOptions(duration=1.0, error_bound=1.0, backend=backend,
                              q0_offset=(0.0, 1.2 if b == 1 else 0.01 * b)) for b in range(3)]
    batch = simulate_batch(robot, ctrls, opts)
    assert batch.status == ["ok", "diverged", "ok"]
    alone = simulate(robot, ctrls[1], opts[1])
    assert alone.status == "diverged"
    np.testing.assert_array_equal(batch.member(1).t, alone.t)
    np.testing.assert_allclose(batch.member(1).q, alone.q, rtol=0, atol=1e-12)
    assert np.isnan(batch.metrics[1]["final_error_rad"])
    for b in (0, 2):
        np.testing.assert_allclose(batch.member(b).q, simulate(robot, ctrls[b], opts[b]).q,
                                   rtol=0, atol=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
def test_fixed_model_members_with_different_models(arm, backend):
    """FixedModelOFT members with θ_model = 0.7θ, 1.0θ, 1.3θ (their τ_d differ) equal their
    single runs (1 s sampled at 500 Hz with a 2^14-count encoder, to 1e-12)."""
    robot, reg, traj, theta = arm
    ctrls = [FixedModelOFT(reg, traj, two_link_preset("recommended"), s * theta)
             for s in (0.7, 1.0, 1.3)]
    opts = SimulationOptions(duration=1.0, q0_offset=(0.02, 0.0), backend=backend,
                             sensor=SensorModel(sample_rate_hz=500.0, encoder_counts_per_rev=2 ** 14))
    batch = simulate_batch(robot, ctrls, opts)
    for b in range(3):
        np.testing.assert_allclose(batch.member(b).tau_cmd, simulate(robot, ctrls[b], opts).tau_cmd,
                                   rtol=0, atol=1e-12)


def test_stacked_controller_evaluates_every_member(arm):
    """stack_controllers: one vectorised evaluate equals each member's own evaluate."""
    ctrls, _ = members(arm)
    stacked = stack_controllers(ctrls)
    ref = ctrls[0].reference(np.array([0.7]))
    row = ref.row(0)
    rng = np.random.default_rng(0)
    q = row.q + rng.normal(0, 0.05, (3, 2))
    z = rng.normal(0, 0.1, (3, 7))
    tau, zd = stacked.evaluate(row, q, z)
    for b in range(3):
        t1, z1 = ctrls[b].evaluate(row, q[b], z[b])
        np.testing.assert_allclose(tau[b], t1, rtol=1e-14)
        np.testing.assert_allclose(zd[b], z1, rtol=1e-14, atol=1e-16)


def test_bad_batches_are_rejected(arm):
    robot, reg, traj, theta = arm
    ctrls, opts = members(arm, 2)
    with pytest.raises(ConfigError, match="differs"):
        simulate_batch(robot, ctrls, [opts[0], replace(opts[1], duration=1.0)])
    with pytest.raises(ConfigError, match="noise_std_rad"):
        simulate_batch(robot, ctrls, [opts[0], replace(opts[1], sensor=replace(
            opts[1].sensor, noise_std_rad=1.0))])
    other = AdaptiveOFT(reg, PAPER_TRAJECTORIES["T3"], two_link_preset("recommended"), theta)
    with pytest.raises(ConfigError, match="trajectory"):
        simulate_batch(robot, [ctrls[0], other])
    with pytest.raises(ConfigError, match="2 options for 3"):
        simulate_batch(robot, ctrls + [ctrls[0]], opts)
    with pytest.raises(ConfigError, match="at least one"):
        simulate_batch(robot, [])


def test_members_of_an_unstackable_controller_type(arm):
    """A controller class without batch support (a finite-difference PD with a post_sample
    memory) is evaluated member by member; the batch still equals the single runs exactly
    (500 Hz, 2^12 counts, noise seeds 1 and 2, 0.3 s)."""
    from oft_control import Controller

    class FDPD(Controller):
        name = "fd_pd_batch_test"

        def __init__(self, trajectory, kp):
            self.trajectory, self.kp = trajectory, np.asarray(kp)

        @property
        def state_size(self):
            return 2

        def initial_state(self, ref0, q_meas0):
            return np.array(q_meas0, float)

        def evaluate(self, ref, q_meas, z):
            assert q_meas.shape == (2,)                       # never batched
            return self.kp * (ref.q - q_meas) - 0.05 * self.kp * (q_meas - z) * 500, 0 * z

        def post_sample(self, ref, q_meas, z):
            return np.array(q_meas, float)

    robot, traj = arm[0], arm[2]
    ctrls = [FDPD(traj, (3000.0, 300.0)), FDPD(traj, (2000.0, 200.0))]
    sensor = SensorModel(sample_rate_hz=500.0, encoder_counts_per_rev=2 ** 12, noise_std_rad=1e-4)
    opts = [SimulationOptions(duration=0.3, sensor=replace(sensor, seed=b + 1)) for b in range(2)]
    batch = simulate_batch(robot, ctrls, opts)
    assert batch.backend == "numpy"
    for b in range(2):
        alone = simulate(robot, ctrls[b], opts[b])
        np.testing.assert_array_equal(batch.member(b).q, alone.q)
        np.testing.assert_array_equal(batch.member(b).tau_cmd, alone.tau_cmd)


def test_worker_processes_give_the_same_batch(arm):
    """workers = 2 (spawned processes, 2 + 1 members) gives bit-identical members and
    metrics to the one-process batch (1 s, sampled at 1 kHz with noise)."""
    robot = arm[0]
    ctrls, opts = members(arm)
    opts = [replace(o, duration=1.0) for o in opts]
    one = simulate_batch(robot, ctrls, opts)
    two = simulate_batch(robot, ctrls, opts, workers=2)
    for b in range(3):
        np.testing.assert_array_equal(two.member(b).q, one.member(b).q)
        np.testing.assert_array_equal(two.member(b).theta_hat, one.member(b).theta_hat)
        assert two.metrics[b]["final_error_rad"] == one.metrics[b]["final_error_rad"]


def test_script_without_main_guard_gets_a_clear_error(tmp_path):
    """workers=2 from a script with no __main__ guard: a clear error, not an endless restart."""
    import subprocess
    import sys
    script = tmp_path / "noguard.py"
    script.write_text(
        "import numpy as np\n"
        "from oft_control import (simulate_batch, SimulationOptions, AdaptiveOFT,\n"
        "    TwoLinkRegressor, load_robot, paper_trajectory, two_link_preset)\n"
        "robot = load_robot('two_link'); reg = TwoLinkRegressor()\n"
        "th = reg.true_parameters(robot)\n"
        "cs = [AdaptiveOFT(reg, paper_trajectory('T1'), two_link_preset('recommended'), s * th)\n"
        "      for s in (0.5, 0.8)]\n"
        "simulate_batch(robot, cs, SimulationOptions(duration=0.2), keep_log=False, workers=2)\n")
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         timeout=300, cwd=tmp_path)
    assert out.returncode != 0
    assert 'must run its top-level code under' in out.stderr
