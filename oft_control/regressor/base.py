"""The regressor interface: Y(q, q̇, q̈) θ = M(q) q̈ + C(q, q̇) q̇ + g(q), and Ẏ along a
desired trajectory (docs/theory.md §2). Shapes: q, v, a, jerk are (n,) or (T, n); the
regressor is (n, p) or (T, n, p).
"""

from __future__ import annotations

import weakref
from abc import ABC, abstractmethod

import numpy as np

from ..model.robot import Robot


class Regressor(ABC):
    """Y(q, v, a) of shape (n, p) with Y θ = inverse dynamics, and Ẏ along a trajectory."""

    num_joints: int
    parameter_names: list[str]

    @property
    def num_parameters(self) -> int:
        """Number p of parameters θ."""
        return len(self.parameter_names)

    @abstractmethod
    def matrix(self, q, v, a) -> np.ndarray:
        """Y(q, v, a), N·m per unit parameter; shape (n, p) or (T, n, p)."""

    @abstractmethod
    def time_derivative(self, q, v, a, jerk) -> np.ndarray:
        """dY/dt along a trajectory with position q, velocity v, acceleration a, jerk (rad/s³)."""

    @abstractmethod
    def true_parameters(self, robot: Robot) -> np.ndarray:
        """θ of a robot (its inertial parameters mapped onto this regressor's parameters)."""

    def plant_parameters(self, robot: Robot, friction=None) -> np.ndarray:
        """θ of a plant (its robot and its friction, where this regressor has friction terms)."""
        return self.true_parameters(robot)

    def along_trajectory(self, trajectory, t) -> tuple[np.ndarray, np.ndarray]:
        """(Y_d, Ẏ_d) at the times t (s) of a desired trajectory, shapes (T, n, p), read-only.

        The last result is kept per regressor (outside the object: it is neither pickled nor
        compared): the batches of ``oft tune`` and of a Monte Carlo set ask for the same
        trajectory on the same grid again and again, and the precompute (≈ 0.5 s for a 20 s
        UR5 grid) is then paid once per process.
        """
        t = np.asarray(t, dtype=float)
        key = trajectory.to_dict()
        last = _LAST_ALONG.get(self)
        if last is not None and last[0] == key and np.array_equal(last[1], t):
            return last[2]
        y, y_dot = self._along_trajectory(trajectory, t)
        for a in (y, y_dot):
            a.flags.writeable = False
        _LAST_ALONG[self] = (key, t.copy(), (y, y_dot))
        return y, y_dot

    def along_trajectory_at(self, trajectory, index: int, spacing: float):
        """(sample, Y_d, Ẏ_d) at the one time t = index · spacing (s): the trajectory sample
        (q_d … q⃛_d) and the (n, p) rows that `along_trajectory` gives at t on the uniform grid
        i · spacing (the simulator's grid of steps and half-steps), computed alone. Pointwise
        regressors ignore `spacing`."""
        from ..trajectory import TrajectorySample
        t = np.array([index * spacing])
        s = trajectory.evaluate(t)
        if type(self)._along_trajectory is Regressor._along_trajectory:   # one evaluation
            y = self.matrix(s.q, s.qd, s.qdd)
            y_dot = self.time_derivative(s.q, s.qd, s.qdd, s.qddd)
        else:
            y, y_dot = self._along_trajectory(trajectory, t)
        return TrajectorySample(s.q[0], s.qd[0], s.qdd[0], s.qddd[0]), y[0], y_dot[0]

    def forget_trajectory(self) -> None:
        """Drop the kept result of `along_trajectory` (a benchmark times the cold precompute)."""
        _LAST_ALONG.pop(self, None)

    def _along_trajectory(self, trajectory, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`along_trajectory` without the memo; subclasses with a faster path override this."""
        s = trajectory.evaluate(t)
        return (self.matrix(s.q, s.qd, s.qdd),
                self.time_derivative(s.q, s.qd, s.qdd, s.qddd))


_LAST_ALONG: "weakref.WeakKeyDictionary[Regressor, tuple]" = weakref.WeakKeyDictionary()
"""regressor → (trajectory.to_dict(), t, (Y_d, Ẏ_d)) of its last `along_trajectory` call."""


def _as_batch(*arrays) -> tuple[bool, list[np.ndarray]]:
    """Promote (n,) inputs to (1, n); report whether they were single samples."""
    single = np.ndim(arrays[0]) == 1
    return single, [np.atleast_2d(np.asarray(x, dtype=float)) for x in arrays]
