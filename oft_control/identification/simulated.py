"""Logs with a known truth, made by oft itself: a run on any trajectory, then the log an
arm's loop would record (encoder quantisation, position noise, torque noise).

`simulate_on` builds the run of a `RunSpec` (robot, plant, sensor, controller) as `oft run`
does but on a trajectory object of the caller's (e.g. a `FourierTrajectory` of `oft excite`),
with the gains sized on that trajectory. `log_from_result` turns the SimResult into a
`TorqueLog`: q = quantise(q_true + noise) — the round-to-nearest count of an encoder with
`encoder_counts` per revolution — and τ = τ_sensor + N(0, τ_noise²), at every
`decimation`-th simulation step. The simulator holds τ_k over [t_k, t_k+1) (zero-order
hold); a joint-torque sensor read at t_k sees the staircase around t_k, so τ_sensor(t_k) =
(τ_k−1 + τ_k)/2, the value at t_k of the continuous torque the staircase stands for (the
hold delays it by half a step). Logging τ_k itself instead puts a half-step time shift
between q and τ.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..errors import ConfigError
from ..experiments.run_spec import RunSpec, build_run, simulate_built
from ..results.sim_result import SimResult
from .log import TorqueLog


def simulate_on(spec: RunSpec, trajectory) -> SimResult:
    """Simulate `spec` with its desired trajectory replaced by `trajectory`."""
    from ..controllers import ControllerSetup, build_controller, check_feasibility
    from ..controllers.sizing import GainSizing, margin_sized_gains

    built = build_run(spec)
    robot = built.robot
    if trajectory.num_joints != robot.nv:
        raise ConfigError(f"the trajectory has {trajectory.num_joints} joints; {robot.name} "
                          f"has {robot.nv}")
    peak = check_feasibility(robot, trajectory, spec.duration)
    theta = built.regressor.true_parameters(robot)
    inertia = np.diag(robot.mass_matrix(trajectory.offset))
    gains = margin_sized_gains(robot.effort_limit, peak, inertia, theta, GainSizing())
    setup = ControllerSetup(built.regressor, trajectory, gains, spec.theta0_scale * theta,
                            built.setup.sample_period)
    controller = build_controller(spec.controller, setup, spec.gains)
    run = replace(built, spec=replace(spec, trajectory=trajectory.name), trajectory=trajectory,
                  controller=controller, setup=setup, peak_required_torque=peak)
    return simulate_built(run)


def log_from_result(result: SimResult, encoder_counts: int | None = 65536,
                    position_noise: float = 1e-4, torque_noise: float = 0.05,
                    decimation: int = 1, seed: int = 0, velocities: bool = False) -> TorqueLog:
    """The log an arm's loop would record of `result` (module docstring).

    Args:
        result: a simulated run (its true q, v and applied τ are used).
        encoder_counts: counts per revolution (None: no quantisation).
        position_noise: standard deviation of the position noise, rad (before quantising).
        torque_noise: standard deviation of the torque noise, N·m.
        decimation: keep every k-th sample (the simulation step × k is the log's period).
        seed: seed of the noise.
        velocities: also log q̇ (the true velocity plus noise / step, rad/s).
    """
    rng = np.random.default_rng(seed)
    applied = result.tau_applied[:-1]                    # the last row is never applied
    sensed = np.vstack([applied[:1], 0.5 * (applied[:-1] + applied[1:])])
    keep = slice(None, None, int(decimation))
    t, q, v, tau = result.t[:-1][keep], result.q[:-1][keep], result.v[:-1][keep], sensed[keep]
    q = q + position_noise * rng.standard_normal(q.shape)
    if encoder_counts:
        count = 2 * np.pi / encoder_counts
        q = np.round(q / count) * count
    tau = tau + torque_noise * rng.standard_normal(tau.shape)
    dq = None
    if velocities:
        step = float(np.median(np.diff(t)))
        dq = v + position_noise / step * rng.standard_normal(v.shape)
    return TorqueLog(t.copy(), q, tau, tuple(result.joint_names), dq, "simulated")
