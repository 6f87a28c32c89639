"""A regressor with joint-friction (and rotor-inertia) columns, and the sizing of their Γ.

`FrictionAwareRegressor` wraps any `Regressor` (closed-form two-link, base parameters) and
appends per-joint columns that are linear in the unknown coefficients (docs/theory.md §7):

    viscous f_v,i:        column q̇_i            (row i only),  Ẏ column q̈_d,i
    Coulomb f_c,i:        column tanh(q̇_i/ε)     (row i only),  Ẏ column (1 − tanh²(q̇_d,i/ε)) q̈_d,i/ε
    rotor inertia J_m,i:  column q̈_i            (row i only),  Ẏ column q⃛_d,i

so Y(q, q̇, q̈) θ_aug = M q̈ + C q̇ + g + f_v q̇ + f_c tanh(q̇/ε) + J_m q̈. The adaptive OFT
evaluates Y and Ẏ on the desired trajectory only (Y_d = Y(q_d, q̇_d, q̈_d)), so the update
law stays velocity-free with these columns as with the rigid-body ones.

Column order of θ_aug: the base regressor's θ, then the enabled blocks in the order viscous
(f_v,1 … f_v,n), Coulomb (f_c,1 … f_c,n), rotor inertia (J_m,1 … J_m,n); on the two-link arm
with viscous and Coulomb: (θ₁ … θ₅, f_v1, f_v2, f_c1, f_c2).
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..model.friction import DEFAULT_SMOOTHING, JointFriction
from ..model.robot import Robot
from .base import Regressor

FRICTION_COLUMNS = ("viscous", "coulomb", "rotor_inertia")
"""The friction-aware regressor's column blocks (``--adapt-friction`` terms), in θ order: the
unknowns f_v, f_c (named as the plant coefficients they estimate) and the rotor inertia J_m."""


def entry_name(joint: str, column: str) -> str:
    """The θ entry name of one joint's friction column: ``<joint>.<column>``."""
    return f"{joint}.{column}"


def columns_named(names) -> list[str]:
    """The column blocks (in `FRICTION_COLUMNS` order) that θ entry names `names` hold."""
    found = {name.rsplit(".", 1)[-1] for name in names}
    return [c for c in FRICTION_COLUMNS if c in found]


class FrictionAwareRegressor(Regressor):
    """`base` regressor + per-joint viscous, Coulomb and rotor-inertia columns.

    Args:
        base: the rigid-body regressor (its columns and parameters come first).
        viscous: append the f_v,i columns q̇_i.
        coulomb: append the f_c,i columns tanh(q̇_i/ε).
        rotor_inertia: append the J_m,i columns q̈_i. Refused when `base` already carries
            armature columns (a `BaseParameterRegressor` with ``include_armature``): the two
            columns would be identical and θ unidentifiable.
        coulomb_smoothing: ε, rad/s, > 0 (match the plant's ε to have an exact model).
    """

    def __init__(self, base: Regressor, viscous: bool = True, coulomb: bool = True,
                 rotor_inertia: bool = False,
                 coulomb_smoothing: float = DEFAULT_SMOOTHING) -> None:
        if not isinstance(base, Regressor):
            raise ConfigError(f"base regressor {base!r} must be a Regressor")
        eps = float(coulomb_smoothing)
        if not np.isfinite(eps) or eps <= 0:
            raise ConfigError(f"coulomb_smoothing ε = {coulomb_smoothing!r} rad/s must be a "
                              f"finite number > 0 (0.01 rad/s suits RK4 at 1 ms)")
        if rotor_inertia and getattr(base, "include_armature", False):
            raise ConfigError("rotor_inertia=True: the base regressor already carries armature "
                              "columns (include_armature=True); use rotor_inertia=False or "
                              "build the base with include_armature=False")
        if not (viscous or coulomb or rotor_inertia):
            raise ConfigError("FrictionAwareRegressor: enable at least one of viscous, "
                              "coulomb, rotor_inertia (or use the base regressor)")
        self.base = base
        self.num_joints = base.num_joints
        self.viscous, self.coulomb, self.rotor_inertia = bool(viscous), bool(coulomb), \
            bool(rotor_inertia)
        self.coulomb_smoothing = eps
        self.blocks = tuple(b for b, on in (("viscous", viscous), ("coulomb", coulomb),
                                            ("rotor_inertia", rotor_inertia)) if on)
        robot = getattr(base, "robot", None)
        joints = (robot.joint_names if robot is not None
                  else [f"joint{i + 1}" for i in range(self.num_joints)])
        self.joint_names = list(joints)
        self.parameter_names = list(base.parameter_names) + [
            entry_name(j, b) for b in self.blocks for j in self.joint_names]

    @property
    def num_base_parameters(self) -> int:
        """Number of the base regressor's parameters (the first columns)."""
        return self.base.num_parameters

    def block_names(self, block: str) -> list[str]:
        """The θ entry names of one column block (``<joint>.<block>``; [] when not enabled)."""
        return ([entry_name(j, block) for j in self.joint_names] if block in self.blocks
                else [])

    @property
    def coulomb_names(self) -> list[str]:
        """The θ entry names of the Coulomb columns (whose shape ε sets)."""
        return self.block_names("coulomb")

    @property
    def friction_slice(self) -> slice:
        """The columns (and θ entries) appended by this wrapper."""
        return slice(self.num_base_parameters, self.num_parameters)

    # --- columns ------------------------------------------------------------------------
    def _diag(self, values: np.ndarray) -> np.ndarray:
        """(…, n) → (…, n, n) with the values on the diagonal (row i, column i)."""
        return values[..., :, None] * np.eye(self.num_joints)

    def friction_columns(self, v, a) -> np.ndarray:
        """The appended columns at velocity v (rad/s) and acceleration a (rad/s²): (…, n, k n)."""
        v = np.asarray(v, dtype=float)
        a = np.asarray(a, dtype=float)
        cols = {"viscous": v, "coulomb": np.tanh(v / self.coulomb_smoothing),
                "rotor_inertia": a}
        return np.concatenate([self._diag(cols[b]) for b in self.blocks], axis=-1)

    def friction_column_rates(self, v, a, jerk) -> np.ndarray:
        """d/dt of `friction_columns` along a trajectory (exact): (…, n, k n)."""
        v = np.asarray(v, dtype=float)
        a = np.asarray(a, dtype=float)
        eps = self.coulomb_smoothing
        rates = {"viscous": a, "coulomb": (1.0 - np.tanh(v / eps) ** 2) * a / eps,
                 "rotor_inertia": np.asarray(jerk, dtype=float)}
        return np.concatenate([self._diag(rates[b]) for b in self.blocks], axis=-1)

    def matrix(self, q, v, a) -> np.ndarray:
        return np.concatenate([self.base.matrix(q, v, a), self.friction_columns(v, a)], axis=-1)

    def time_derivative(self, q, v, a, jerk) -> np.ndarray:
        return np.concatenate([self.base.time_derivative(q, v, a, jerk),
                               self.friction_column_rates(v, a, jerk)], axis=-1)

    def _along_trajectory(self, trajectory, t) -> tuple[np.ndarray, np.ndarray]:
        """(Y_d, Ẏ_d): the base regressor's own (fast) path, with the exact columns appended."""
        y, y_dot = self.base._along_trajectory(trajectory, t)   # not memoised twice
        s = trajectory.evaluate(t)
        return (np.concatenate([y, self.friction_columns(s.qd, s.qdd)], axis=-1),
                np.concatenate([y_dot, self.friction_column_rates(s.qd, s.qdd, s.qddd)],
                               axis=-1))

    def along_trajectory_at(self, trajectory, index: int, spacing: float):
        """(sample, Y_d, Ẏ_d) at t = index · spacing: the base regressor's, with the exact
        columns appended."""
        s, y, y_dot = self.base.along_trajectory_at(trajectory, index, spacing)
        return (s, np.concatenate([y, self.friction_columns(s.qd, s.qdd)], axis=-1),
                np.concatenate([y_dot, self.friction_column_rates(s.qd, s.qdd, s.qddd)],
                               axis=-1))

    # --- true values --------------------------------------------------------------------
    def plant_parameters(self, robot: Robot, friction=None) -> np.ndarray:
        """θ_aug of a plant: its robot's θ and its friction (`true_parameters`)."""
        return self.true_parameters(robot, friction=friction)

    def true_parameters(self, robot: Robot, friction: JointFriction | None = None,
                        armature=None) -> np.ndarray:
        """θ_aug of a plant: the base θ of `robot`, then its true f_v, f_c, J_m.

        Args:
            robot: the plant's rigid body (the base regressor maps it to θ). When the base
                regressor has no armature columns its θ excludes the armature, which the
                J_m columns then carry (``rotor_inertia=True``); when the base regressor
                carries armature columns, rotor_inertia is refused (no double columns).
            friction: the plant's friction; None is a frictionless plant (f_v = f_c = 0).
                Viscous and Coulomb coefficients are taken as they are (for ``stribeck``
                the f_s − f_c hump is left out: no column represents it); a ``sigmoid`` term
                has no f_v/f_c equivalent, so those entries are NaN ("no true value").
            armature (array_like | None): J_m per joint, kg·m² (default the model's ``armature``).
        """
        theta = np.asarray(self.base.true_parameters(robot), dtype=float)
        n = self.num_joints
        f_v, f_c = np.zeros(n), np.zeros(n)
        if friction is not None:
            if friction.num_joints != n:
                raise ConfigError(f"friction has {friction.num_joints} joints; the regressor "
                                  f"has {n}")
            if friction.viscous is not None:
                f_v = np.asarray(friction.viscous, float)
            if friction.coulomb is not None:
                f_c = np.asarray(friction.coulomb, float)
            if "sigmoid" in friction.terms:
                f_v, f_c = np.full(n, np.nan), np.full(n, np.nan)
        if armature is None:
            armature = np.asarray(robot.model.armature, float)
        j_m = np.asarray(armature, dtype=float).ravel()
        if j_m.shape != (n,):
            raise ConfigError(f"armature {j_m.tolist()} kg·m² needs {n} values")
        values = {"viscous": f_v, "coulomb": f_c, "rotor_inertia": j_m}
        return np.concatenate([theta] + [values[b] for b in self.blocks])


def columns_estimating(base: Regressor, friction: JointFriction | None = None,
                       armature=None) -> FrictionAwareRegressor | None:
    """`base` with the columns that estimate a plant's viscous and Coulomb friction (those
    terms of `friction`, its ε) and, given `armature`, the rotor inertia (left out when
    `base` carries armature columns itself); None when there is nothing to estimate."""
    viscous = friction is not None and friction.viscous is not None
    coulomb = friction is not None and friction.coulomb is not None
    rotor = armature is not None and not getattr(base, "include_armature", False)
    if not (viscous or coulomb or rotor):
        return None
    eps = DEFAULT_SMOOTHING
    if friction is not None and friction.smoothing is not None:
        values = np.ravel(np.asarray(friction.smoothing, float))
        if not np.all(values == values[0]):
            raise ConfigError(f"Coulomb smoothing ε = {values.tolist()} rad/s differs by joint; "
                              f"the Coulomb columns take one ε")
        eps = float(values[0])
    return FrictionAwareRegressor(base, viscous=viscous, coulomb=coulomb, rotor_inertia=rotor,
                                  coulomb_smoothing=eps)


def friction_column_peaks(regressor: FrictionAwareRegressor, trajectory, duration: float,
                          dt: float = 1e-3) -> np.ndarray:
    """sup_t |Y_c,i(t)| of the appended blocks along a trajectory on [0, duration]: (k, n),
    evaluated `CHUNK` samples at a time (bounded memory for long runs)."""
    if not (np.isfinite(duration) and duration >= 0):     # else no sample: no peak to return
        raise ConfigError(f"friction column peaks: duration = {duration!r} s must be a finite "
                          f"number ≥ 0", value=duration, valid=">= 0")
    samples = int(round(duration / dt)) + 1
    step = duration / (samples - 1) if samples > 1 else 0.0
    n, peak = regressor.num_joints, None
    for start in range(0, samples, CHUNK):
        t = np.arange(start, min(samples, start + CHUNK)) * step     # = np.linspace's grid
        if start + CHUNK >= samples:
            t[-1] = duration
        s = trajectory.evaluate(t)
        cols = regressor.friction_columns(s.qd, s.qdd)       # (T, n, k n)
        diag = np.abs(cols[:, np.arange(n)[None, :], np.arange(cols.shape[-1]).reshape(-1, n)])
        part = diag.max(axis=0)                             # (k, n)
        peak = part if peak is None else np.maximum(peak, part)
    assert peak is not None                       # samples ≥ 1 for a duration ≥ 0
    return peak


CHUNK = 65_536
"""Samples evaluated at a time by `friction_column_peaks`."""
