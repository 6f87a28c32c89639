"""Pinocchio's joint-torque regressor reduced to base parameters by QR with column pivoting,
for any URDF arm (docs/theory.md §2); Ẏ exact in q̈ and q̇, a central difference along q.
"""

from __future__ import annotations

import functools
import hashlib
import io
import zipfile

import numpy as np
import pinocchio as pin

from ..errors import ConfigError
from ..model.robot import Robot
from .base import Regressor, _as_batch


def full_regressor(robot: Robot, q, v, a) -> np.ndarray:
    """Pinocchio's joint-torque regressor Y_full (n × 10·bodies) with Y_full π = RNEA − armature·a
    (always 2-D: Pinocchio returns a one-joint arm's single row as a vector)."""
    y = pin.computeJointTorqueRegressor(robot.model, robot.data, np.asarray(q, float),
                                        np.asarray(v, float), np.asarray(a, float))
    return np.array(y, dtype=float).reshape(robot.nv, -1)


def random_states(robot: Robot, count: int, rng: np.random.Generator):
    """Random (q, v, a) within the position limits (or ±π where unbounded), |v|, |a| ≲ 3."""
    lo, hi = robot.position_limits
    lo = np.where(np.isfinite(lo) & (lo > -10), lo, -np.pi)
    hi = np.where(np.isfinite(hi) & (hi < 10), hi, np.pi)
    for _ in range(count):
        q = rng.uniform(lo, hi)
        yield q, rng.uniform(-3, 3, robot.nv), rng.uniform(-3, 3, robot.nv)


def base_decomposition(stacked: np.ndarray, rank_tol: float):
    """(independent, dependent, β, rank gap, dropped pivot, cond(R₁)) of the pivoted QR of the
    stacked full regressor (see `BaseParameterRegressor`).

    Kept in the disk cache (`model.disk_cache`) under the SHA-256 of the matrix's bytes, the
    tolerance, this file and the numpy/scipy versions: the same arm gets the same answer
    without importing scipy (≈ 0.3–0.6 s); any other matrix is decomposed afresh."""
    from ..model.disk_cache import entry_path, write_entry

    key = hashlib.sha256(_code_key().encode() + repr((stacked.shape, rank_tol)).encode()
                         + np.ascontiguousarray(stacked, dtype=float).tobytes()).hexdigest()
    path = entry_path("base_parameters", f"{key}.npz")
    cached = _read_decomposition(path, stacked.shape[1])
    if cached is not None:
        return cached
    import scipy.linalg  # here: a two-link run never needs scipy (≈ 0.3 s to import)

    r, perm = scipy.linalg.qr(stacked, mode="r", pivoting=True)   # Q is not needed
    diag = np.abs(np.diag(r))
    rank = int(np.sum(diag > rank_tol * diag[0]))
    rank_gap = (float(diag[rank - 1] / diag[0]),
                float(diag[rank] / diag[0]) if rank < diag.size else 0.0)
    # |R_rr| of the first column treated as dependent: every dependent column of the stacked
    # regressor lies within this 2-norm of the span of the base columns (pivoted QR).
    dropped_pivot = float(diag[rank]) if rank < diag.size else 0.0
    independent = np.sort(perm[:rank])
    order = np.argsort(perm[:rank])            # keep the base columns in π order
    r1, r2 = r[:rank, :rank], r[:rank, rank:]
    beta = scipy.linalg.solve_triangular(r1, r2)          # (rank, n_full - rank)
    dependent = perm[rank:]
    # cond(Y_stacked[:, base columns]) = cond(R1): column order does not change singular values.
    condition_number = float(np.linalg.cond(r1))
    out = (independent, dependent, beta[order], rank_gap, dropped_pivot, condition_number)
    if path is not None:
        buf = io.BytesIO()
        np.savez(buf, independent=independent, dependent=dependent, beta=out[2],
                 scalars=np.array([*rank_gap, dropped_pivot, condition_number]))
        write_entry(path, buf.getvalue())
    return out


@functools.cache
def _code_key() -> str:
    """This file's SHA-256 and the numpy and scipy versions (part of every cache key)."""
    from importlib.metadata import version
    from pathlib import Path

    return (hashlib.sha256(Path(__file__).read_bytes()).hexdigest()
            + f"/numpy {np.__version__}/scipy {version('scipy')}")


def _read_decomposition(path, n_full: int):
    """A cached `base_decomposition` (None when absent, unreadable or inconsistent)."""
    if path is None or not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as npz:
            ind, dep, beta, scalars = (np.array(npz[k]) for k in
                                       ("independent", "dependent", "beta", "scalars"))
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):
        return None
    rank = ind.size
    if not (ind.ndim == dep.ndim == 1 and ind.dtype.kind == dep.dtype.kind == "i"
            and rank + dep.size == n_full and beta.shape == (rank, n_full - rank)
            and scalars.shape == (4,) and rank > 0
            and np.array_equal(np.sort(np.concatenate([ind, dep])), np.arange(n_full))):
        return None
    return ind, dep, beta, (float(scalars[0]), float(scalars[1])), float(scalars[2]), \
        float(scalars[3])


class BaseParameterRegressor(Regressor):
    """Pinocchio's full regressor reduced to a base (identifiable) parameter set.

    The full parameter vector is π (10 per body, `Robot.standard_parameters`), followed by the
    n rotor inertias ``model.armature`` when any is non-zero (RNEA adds armature·q̈, so those
    columns are diag(q̈)). The base set comes from QR with column pivoting on the full
    regressor stacked at `samples` random states: a column is dependent when its
    |R_ii| ≤ `rank_tol` · |R_00|. Then Y_base = Y_full[:, independent] and
    θ_base = K π_full with K = [I | β] (`base_map`), so Y_base θ_base = Y_full π_full = RNEA.

    Args:
        robot: the arm (its kinematics are used; its inertias only give `true_parameters`).
        samples: number of random states stacked (default max(50, 20 · full size / joints)).
        rank_tol: relative tolerance of the numerical rank (the gap between the last kept and
            the first dropped |R_ii| / |R_00| is about 1e-2 → 1e-15 for UR5 and Panda).
        seed: seed of the random states.
        include_armature: add the rotor-inertia columns (default: when any armature ≠ 0).
    """

    def __init__(self, robot: Robot, samples: int | None = None, rank_tol: float = 1e-8,
                 seed: int = 0, include_armature: bool | None = None) -> None:
        self.robot = robot.copy()
        self.num_joints = robot.nv
        if include_armature is None:
            include_armature = bool(np.any(np.asarray(robot.model.armature) != 0))
        self.include_armature = include_armature
        n_full = 10 * robot.num_bodies + (robot.nv if include_armature else 0)
        self.num_full_parameters = n_full
        samples = samples or max(50, 20 * n_full // robot.nv)
        rng = np.random.default_rng(seed)
        stacked = np.vstack([self._full(q, v, a)
                             for q, v, a in random_states(self.robot, samples, rng)])
        (self.independent, self.dependent, self.beta, self.rank_gap, self.dropped_pivot,
         self.condition_number) = base_decomposition(stacked, rank_tol)
        self.rank_tol = rank_tol
        body_fields = ["m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz"]
        bodies = list(robot.model.names)[1:]
        full_names = ([f"{bodies[i // 10]}.{body_fields[i % 10]}" for i in range(10 * len(bodies))]
                      + ([f"{b}.armature" for b in bodies] if include_armature else []))
        self.full_parameter_names = full_names
        self.parameter_names = [full_names[i] +
                                ("+..." if np.any(np.abs(self.beta[k]) > 1e-12) else "")
                                for k, i in enumerate(self.independent)]

    def _full(self, q, v, a) -> np.ndarray:
        y = full_regressor(self.robot, q, v, a)
        if self.include_armature:
            y = np.hstack([y, np.diag(np.asarray(a, float))])
        return y

    def full_parameters(self, robot: Robot) -> np.ndarray:
        """π_full of a robot: its standard parameters (and armature, if included)."""
        pi = robot.standard_parameters()
        if self.include_armature:
            pi = np.concatenate([pi, np.asarray(robot.model.armature, float)])
        return pi

    def base_map(self) -> np.ndarray:
        """K (p × full size) with θ_base = K π_full."""
        k = np.zeros((len(self.independent), self.num_full_parameters))
        k[np.arange(len(self.independent)), self.independent] = 1.0
        k[:, self.dependent] += self.beta
        return k

    def true_parameters(self, robot: Robot) -> np.ndarray:
        if robot.num_bodies != self.robot.num_bodies:
            raise ConfigError(f"{robot.name} has {robot.num_bodies} bodies; this regressor was "
                              f"built for {self.robot.num_bodies}")
        return self.base_map() @ self.full_parameters(robot)

    def _y(self, q, v, a) -> np.ndarray:
        return self._full(q, v, a)[:, self.independent]

    def matrix(self, q, v, a) -> np.ndarray:
        single, (q, v, a) = _as_batch(q, v, a)
        out = np.empty((q.shape[0], self.num_joints, len(self.independent)))
        if self.include_armature:
            for k in range(q.shape[0]):
                out[k] = self._y(q[k], v[k], a[k])
        else:                      # hot path of the reference precompute: no temporaries
            model, data, cols = self.robot.model, self.robot.data, self.independent
            regressor, n = pin.computeJointTorqueRegressor, self.num_joints
            for k in range(q.shape[0]):        # reshape: a one-joint arm's row comes as a vector
                np.take(regressor(model, data, q[k], v[k], a[k]).reshape(n, -1), cols, axis=1,
                        out=out[k])
        return out[0] if single else out

    def _along_trajectory(self, trajectory, t) -> tuple[np.ndarray, np.ndarray]:
        """(Y_d, Ẏ_d) on a time grid; on a uniform grid Ẏ_d is a 4th-order central difference.

        On a uniform grid of ≥ 5 points (the simulator's steps and half-steps) Y_d is evaluated
        at two extra points each side and Ẏ_d(t) = [Y(t−2h) − 8Y(t−h) + 8Y(t+h) − Y(t+2h)]/(12h):
        one Pinocchio call per point instead of seven, with a truncation error h⁴·Y⁽⁵⁾/30
        (≈ 1e-13 at h = 0.5 ms) and a rounding error ≈ 1e-15·|Y|/h (≈ 1e-11 relative), the
        same order as the q-difference of `time_derivative`. Other grids use `time_derivative`.
        """
        t = np.asarray(t, dtype=float)
        if t.ndim != 1 or t.size < 5:
            return super()._along_trajectory(trajectory, t)
        h = (t[-1] - t[0]) / (t.size - 1)
        if not h > 0 or np.max(np.abs(np.diff(t) - h)) > 1e-9 * max(h, abs(t[-1])):
            return super()._along_trajectory(trajectory, t)
        wide = t[0] + h * np.arange(-2, t.size + 2)
        s = trajectory.evaluate(wide)
        y = self._grid(s.q, s.qd, s.qdd)
        # (y₋₂ − 8y₋₁ + 8y₊₁ − y₊₂)/(12h), the same operations in the same order, in place
        y_dot = np.multiply(y[1:-3], 8)
        np.subtract(y[:-4], y_dot, out=y_dot)
        y_dot += np.multiply(y[3:-1], 8)
        y_dot -= y[4:]
        y_dot /= 12 * h
        return y[2:-2], y_dot

    def _grid(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """`matrix` on a long grid, read from the disk cache when this arm, these columns and
        these (q, v, a) were computed before (`grid_cache`: keyed by exactly those bytes)."""
        from . import grid_cache

        if q.shape[0] < grid_cache.MIN_POINTS:
            return self.matrix(q, v, a)
        key = grid_cache.grid_key(self.robot.model.saveToString(), self.independent,
                                  self.include_armature, q, v, a,
                                  f"{type(self).__module__}.{type(self).__qualname__}")
        shape = (q.shape[0], self.num_joints, len(self.independent))
        y = grid_cache.load_grid(key, shape)
        if y is None:
            y = self.matrix(q, v, a)
            grid_cache.store_grid(key, y)
        return y

    def along_trajectory_at(self, trajectory, index: int, spacing: float):
        """(sample, Y_d, Ẏ_d) at t = index · spacing: Y at the five grid points around t and
        the 4th-order central difference of `_along_trajectory` (the same points, the same
        sums)."""
        from ..trajectory import TrajectorySample
        wide = spacing * (index + np.arange(-2, 3))
        s = trajectory.evaluate(wide)
        y = self.matrix(s.q, s.qd, s.qdd)
        y_dot = (y[:1] - 8 * y[1:2] + 8 * y[3:4] - y[4:]) / (12 * spacing)
        return TrajectorySample(s.q[2], s.qd[2], s.qdd[2], s.qddd[2]), y[2], y_dot[0]

    def time_derivative(self, q, v, a, jerk, step: float = 1e-5) -> np.ndarray:
        """dY/dt: exact in jerk (affine in a) and in a (quadratic in v), central difference in q."""
        single, (q, v, a, j) = _as_batch(q, v, a, jerk)
        model = self.robot.model
        zero = np.zeros(self.num_joints)
        out = np.empty((q.shape[0], self.num_joints, len(self.independent)))
        for k, (qk, vk, ak, jk) in enumerate(zip(q, v, a, j)):
            d_jerk = self._y(qk, zero, jk) - self._y(qk, zero, zero)
            d_acc = 0.5 * (self._y(qk, vk + ak, zero) - self._y(qk, vk - ak, zero))
            h = step / max(1.0, float(np.max(np.abs(vk))))
            qp = pin.integrate(model, qk, vk * h)
            qm = pin.integrate(model, qk, -vk * h)
            d_pos = (self._y(qp, vk, ak) - self._y(qm, vk, ak)) / (2 * h)
            out[k] = d_jerk + d_acc + d_pos
        return out[0] if single else out
