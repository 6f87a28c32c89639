"""Can the actuators follow a trajectory at all?  sup_t |τ_d,i| against τ_i^max (docs/theory.md §4)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import InfeasibleTrajectoryError, format_vector
from ..model.robot import Robot
from ..trajectory import DesiredTrajectory


def required_torque(robot: Robot, trajectory: DesiredTrajectory, duration: float,
                    dt: float = 1e-3) -> np.ndarray:
    """τ_d(t) = M(q_d) q̈_d + C(q_d, q̇_d) q̇_d + g(q_d) on a grid of step dt, N·m, (T, n)."""
    t = np.linspace(0.0, duration, int(round(duration / dt)) + 1)
    s = trajectory.evaluate(t)
    return np.array([robot.inverse_dynamics(q, v, a) for q, v, a in zip(s.q, s.qd, s.qdd)])


PEAK_CHUNK = 65_536
"""Samples of the grid evaluated at a time by `peak_required_torque` (bounded memory)."""


def _required_chunks(robot: Robot, trajectory, duration: float, dt: float):
    """(first sample index, τ_d of the chunk (m, n)) over the grid of `required_torque`,
    `PEAK_CHUNK` samples at a time."""
    samples = int(round(duration / dt)) + 1
    step = duration / (samples - 1) if samples > 1 else 0.0
    for start in range(0, samples, PEAK_CHUNK):
        t = np.arange(start, min(samples, start + PEAK_CHUNK)) * step   # = np.linspace's grid
        if start + PEAK_CHUNK >= samples:
            t[-1] = duration
        s = trajectory.evaluate(t)
        rnea, model, data = pin.rnea, robot.model, robot.data   # `Robot.inverse_dynamics`, bare
        q, qd, qdd = (np.asarray(x, float) for x in (s.q, s.qd, s.qdd))
        yield start, np.array([rnea(model, data, q[k], qd[k], qdd[k]).copy()
                               for k in range(len(t))])


def peak_required_torque(robot: Robot, trajectory: DesiredTrajectory, duration: float,
                         dt: float = 1e-3) -> np.ndarray:
    """sup_t |τ_d,i| on the grid of `required_torque`, N·m (n,), computed `PEAK_CHUNK`
    samples at a time, so a long run needs no more memory than a short one (NaN when a
    τ_d is not finite)."""
    peak = np.zeros(robot.nv)
    for _, tau in _required_chunks(robot, trajectory, duration, dt):
        peak = np.maximum(peak, np.abs(tau).max(axis=0))       # NaN propagates
    return peak


def _first_over(robot: Robot, trajectory, duration: float, dt: float) -> tuple[int, int]:
    """(sample index, joint) where |τ_d| first reaches the limit (NaN counts as over)."""
    for start, tau in _required_chunks(robot, trajectory, duration, dt):
        hits = np.argwhere(~(np.abs(tau) < robot.effort_limit))
        if hits.size:
            return start + int(hits[0][0]), int(hits[0][1])
    return 0, 0


def check_feasibility(robot: Robot, trajectory: DesiredTrajectory, duration: float,
                      dt: float = 1e-3) -> np.ndarray:
    """Return sup_t |τ_d| (N·m) or raise `InfeasibleTrajectoryError` naming the joints over limit."""
    peak = peak_required_torque(robot, trajectory, duration, dt)
    over = np.flatnonzero(~(peak < robot.effort_limit))   # NaN counts as over
    if over.size:
        names = robot.joint_names

        def num(x: float) -> str:
            return f"{x:.1f}" if abs(x) >= 1 else f"{x:.3g}"

        first, joint = _first_over(robot, trajectory, duration, dt)
        detail = "; ".join(f"{names[i]} needs {num(peak[i])} N·m, has {num(robot.effort_limit[i])}"
                           for i in over)
        raise InfeasibleTrajectoryError(
            f"trajectory {trajectory.name!r} is infeasible on {robot.name}: it needs up to "
            f"{format_vector(peak, 'N·m')} but the torque limits are "
            f"{format_vector(robot.effort_limit, 'N·m')} ({detail}); first over the limit "
            f"at t = {first * dt:.3g} s ({names[joint]})")
    return peak
