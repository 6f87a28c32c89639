"""The identification model: the base-parameter regressor of the controller (Pinocchio's
joint-torque regressor reduced by pivoted QR, `BaseParameterRegressor`) with per-joint
friction columns (viscous q̇, Coulomb tanh(q̇/ε), optional constant offset) and optional
rotor-inertia (armature) parameters:

    τ = Y_base(q, q̇, q̈) θ_base + diag(q̇) f_v + diag(tanh(q̇/ε)) f_c + f_0.

With ``armature`` the rotor inertias J_m are part of the full parameter vector before the base
reduction (`BaseParameterRegressor(include_armature=True)`), so the J_m that cannot be told
apart from a link's inertia (e.g. joint 1's, about the same axis as link 1's I_zz) are folded
into that base parameter instead of making the regressor rank-deficient.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..model.friction import DEFAULT_SMOOTHING, JointFriction
from ..model.robot import Robot
from ..regressor.base_parameters import BaseParameterRegressor
from ..regressor.friction import FrictionAwareRegressor

FRICTION_COLUMNS = ("viscous", "coulomb", "offset")
"""Friction column blocks the model may have, in θ order (named as the plant coefficients they
estimate; ``offset`` is a constant torque per joint, not a friction law)."""
DEFAULT_FRICTION_COLUMNS = FRICTION_COLUMNS[:2]
"""The friction columns of a fit unless asked otherwise: viscous and Coulomb."""


@dataclass(frozen=True)
class Stacked:
    """The regressor stacked over samples: W (N·n, p) and τ (N·n,), rows sample-major."""

    w: np.ndarray
    tau: np.ndarray
    num_joints: int


class IdentificationModel:
    """Base parameters + friction (+ armature) of an arm, linear in θ.

    Args:
        robot: the arm (kinematics; its inertias give the catalogue values `catalogue_theta`).
        friction: friction column blocks from `FRICTION_COLUMNS` (any subset, in any order).
        armature: identify rotor inertias J_m (kg·m²) as well.
        coulomb_smoothing: ε of the Coulomb column tanh(q̇/ε), rad/s (the plant's, when known).
    """

    def __init__(self, robot: Robot, friction=DEFAULT_FRICTION_COLUMNS, armature: bool = False,
                 coulomb_smoothing: float = DEFAULT_SMOOTHING) -> None:
        unknown = [f for f in friction if f not in FRICTION_COLUMNS]
        if unknown:
            raise ConfigError(f"friction columns {unknown} are unknown; valid: "
                              f"{list(FRICTION_COLUMNS)}", value=unknown,
                              valid=list(FRICTION_COLUMNS))
        self.robot = robot.copy()
        self.base = BaseParameterRegressor(self.robot, include_armature=armature)
        self.armature = bool(armature)
        self.blocks = tuple(b for b in FRICTION_COLUMNS if b in friction)
        self.num_joints = robot.nv
        self.coulomb_smoothing = float(coulomb_smoothing)
        physical = [b for b in self.blocks if b != "offset"]
        self._columns = (FrictionAwareRegressor(self.base, viscous="viscous" in physical,
                                                coulomb="coulomb" in physical,
                                                coulomb_smoothing=coulomb_smoothing)
                         if physical else None)
        joints = robot.joint_names
        self.parameter_names = list(self.base.parameter_names) + [
            f"{j}.{b}" for b in self.blocks for j in joints]

    # --- sizes and slices -------------------------------------------------------------
    @property
    def num_parameters(self) -> int:
        """p = base parameters + friction parameters."""
        return len(self.parameter_names)

    @property
    def num_base(self) -> int:
        """Number of rigid-body (+ armature) base parameters, the first entries of θ."""
        return self.base.num_parameters

    def block(self, name: str) -> slice:
        """θ entries of a friction block (``viscous``, ``coulomb``, ``offset``)."""
        if name not in self.blocks:
            raise ConfigError(f"the model has no {name!r} friction columns; it has "
                              f"{list(self.blocks)}")
        k = self.blocks.index(name)
        start = self.num_base + k * self.num_joints
        return slice(start, start + self.num_joints)

    # --- columns ------------------------------------------------------------------------
    def matrix(self, q, dq, ddq) -> np.ndarray:
        """Y(q, q̇, q̈) of shape (T, n, p) for samples of shape (T, n)."""
        q, dq, ddq = (np.atleast_2d(np.asarray(x, float)) for x in (q, dq, ddq))
        parts = [self.base.matrix(q, dq, ddq)]
        if self._columns is not None:
            parts.append(self._columns.friction_columns(dq, ddq))
        if "offset" in self.blocks:
            parts.append(np.broadcast_to(np.eye(self.num_joints), q.shape[:1] + 2 * (q.shape[1],)))
        return np.concatenate(parts, axis=-1)

    def stack(self, q, dq, ddq, tau) -> Stacked:
        """W and τ stacked over the samples (rows: sample 0 joints 0…n−1, sample 1, …)."""
        y = self.matrix(q, dq, ddq)
        return Stacked(y.reshape(-1, self.num_parameters), np.asarray(tau, float).reshape(-1),
                       self.num_joints)

    # --- parameter vectors ----------------------------------------------------------------
    def full_parameters(self, robot: Robot, armature=None) -> np.ndarray:
        """π_full of a robot: 10 standard parameters per body (+ J_m when `armature`)."""
        pi = robot.standard_parameters()
        if self.armature:
            j_m = robot.model.armature if armature is None else armature
            pi = np.concatenate([pi, np.asarray(j_m, float)])
        return pi

    def theta(self, robot: Robot, friction: JointFriction | None = None, armature=None,
              offset=None) -> np.ndarray:
        """θ of a plant: base parameters of `robot` (with `armature`, kg·m², default the
        model's), then f_v, f_c of `friction` (0 when absent) and the offsets (0)."""
        theta_b = self.base.base_map() @ self.full_parameters(robot, armature)
        n = self.num_joints
        values = {"viscous": np.zeros(n), "coulomb": np.zeros(n),
                  "offset": np.zeros(n) if offset is None else np.asarray(offset, float)}
        if friction is not None:
            if friction.viscous is not None:
                values["viscous"] = np.asarray(friction.viscous, float)
            if friction.coulomb is not None:
                values["coulomb"] = np.asarray(friction.coulomb, float)
        return np.concatenate([theta_b] + [values[b] for b in self.blocks])

    def friction_of(self, theta) -> JointFriction | None:
        """The viscous + Coulomb part of θ as a plant friction (None without those columns);
        offsets are not a friction law and are left out."""
        theta = np.asarray(theta, float)
        terms = [b for b in ("viscous", "coulomb") if b in self.blocks]
        if not terms:
            return None
        coeffs: dict[str, Any] = {b: np.maximum(theta[self.block(b)], 0.0) for b in terms}
        if "coulomb" in terms:
            coeffs["smoothing"] = self.coulomb_smoothing
        return JointFriction("+".join(terms), **coeffs)
