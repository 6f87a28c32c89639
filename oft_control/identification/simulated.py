"""Logs with a known truth, made by oft itself: a run on any trajectory, then the log an
arm's loop would record (encoder quantisation, position noise, torque noise).

`simulate_on` builds the run of a `RunSpec` (robot, plant, sensor, controller) as `oft run`
does but on a trajectory object of the caller's (e.g. a `FourierTrajectory` of `oft excite`),
with the gains sized on that trajectory, optionally with a previous identification's model as
the controller's feedforward (the second pass of an identification: a closed loop whose
feedback has little left to correct, so the logged torque carries little that q cannot
resolve). `log_from_result` turns the SimResult into a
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

FEEDFORWARD_COLUMNS = "viscous+coulomb+rotor_inertia"
"""The controller's friction-aware columns when it is given an identified feedforward."""


def simulate_on(spec: RunSpec, trajectory, sizing=None, identified=None) -> SimResult:
    """Simulate `spec` with its desired trajectory replaced by `trajectory`.

    Args:
        spec: robot, plant, sensor, controller (with `spec.adapt_friction` the law has those
            friction columns, as in `oft run`).
        trajectory: the desired trajectory (e.g. an `oft excite` `FourierTrajectory`).
        sizing: how the gains are sized on that trajectory (`GainSizing`; None: the default).
        identified: an `Identification` whose consistent fit becomes the controller's model
            θ (its links' base parameters, viscous and Coulomb friction and rotor inertias on
            the columns `FEEDFORWARD_COLUMNS`), replacing spec.theta0_scale · θ: an
            excitation run re-made with a previous identification's feedforward.
    """
    from ..controllers import ControllerSetup, build_controller, check_feasibility
    from ..controllers.sizing import GainSizing, margin_sized_gains
    from ..experiments.run_spec import friction_setup

    if identified is not None:
        spec = replace(spec, adapt_friction=FEEDFORWARD_COLUMNS,
                       coulomb_smoothing=identified.model.coulomb_smoothing)
    built = build_run(spec)
    robot = built.robot
    if trajectory.num_joints != robot.nv:
        raise ConfigError(f"the trajectory has {trajectory.num_joints} joints; {robot.name} "
                          f"has {robot.nv}")
    peak = check_feasibility(robot, trajectory, spec.duration)
    theta = built.regressor.true_parameters(robot)
    inertia = np.diag(robot.mass_matrix(trajectory.offset))
    gains = margin_sized_gains(robot.effort_limit, peak, inertia, theta,
                               sizing or GainSizing())
    setup = ControllerSetup(built.regressor, trajectory, gains, spec.theta0_scale * theta,
                            built.setup.sample_period)
    if spec.adapt_friction:
        setup = friction_setup(setup, spec, robot, peak)
    if identified is not None:
        armature = identified.identified_armature()
        model = setup.regressor.true_parameters(
            identified.identified_robot(), identified.identified_friction(),
            np.zeros(robot.nv) if armature is None else armature)
        setup = replace(setup, theta_model=model)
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
