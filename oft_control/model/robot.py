"""`Robot`: a typed facade over a Pinocchio model and data (dynamics, parameters, limits).

All quantities are in SI units: q in rad, v in rad/s, a in rad/s², τ in N·m.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import ConfigError, format_vector

log = logging.getLogger(__name__)



@dataclass
class Robot:
    """A fixed-base arm: Pinocchio model + data with snake_case dynamics helpers.

    Attributes:
        model: the Pinocchio model (owned; do not share its ``data`` across threads).
        name: a short name (``two_link``, ``ur5``, or the URDF file stem).
        urdf_path: the URDF the model came from, if any (used by the animation).
        package_dirs: folders that resolve ``package://`` mesh URIs of that URDF.
        effort_limit: τ_max per joint, N·m (a copy; the model's own limits are not used afterwards).
        home: a home posture q (rad), e.g. the SRDF reference posture; None → `neutral_posture`.
        locked_joints: joints removed from the URDF's model and the value (rad or m) they are
            locked at (e.g. Panda's fingers), so a viewer can rebuild the full posture.
        source: where the model came from: ``bundled``, ``example-robot-data`` or ``urdf``.
    """

    model: pin.Model
    name: str
    urdf_path: Path | None = None
    package_dirs: tuple[Path, ...] = ()
    # None → the model's limits, set in __post_init__ (the field holds an array afterwards)
    effort_limit: np.ndarray = field(default=None)  # type: ignore[arg-type]
    home: np.ndarray | None = None
    locked_joints: dict[str, float] = field(default_factory=dict)
    source: str = "urdf"
    data: pin.Data = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.effort_limit is None:
            self.effort_limit = np.array(self.model.effortLimit, dtype=float)
        self.effort_limit = np.asarray(self.effort_limit, dtype=float).copy()
        if self.effort_limit.shape != (self.model.nv,):
            raise ConfigError(
                f"effort limit {format_vector(self.effort_limit, 'N·m')} has "
                f"{self.effort_limit.size} values; {self.name} has {self.model.nv} joints")
        if self.home is not None:
            self.home = np.asarray(self.home, dtype=float).copy()
            if self.home.shape != (self.model.nq,):
                raise ConfigError(f"home posture {format_vector(self.home, 'rad')} has "
                                  f"{self.home.size} values; {self.name} has {self.model.nq}")
        self.data = self.model.createData()

    # --- sizes and names ---------------------------------------------------------------------
    @property
    def nq(self) -> int:
        """Size of the configuration vector q."""
        return self.model.nq

    @property
    def nv(self) -> int:
        """Number of degrees of freedom (size of v, a and τ)."""
        return self.model.nv

    @property
    def joint_names(self) -> list[str]:
        """Names of the moving joints, in q order."""
        return [name for name in list(self.model.names)[1:]]

    @property
    def position_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper joint position limits, rad."""
        return (np.array(self.model.lowerPositionLimit), np.array(self.model.upperPositionLimit))

    def home_posture(self) -> np.ndarray:
        """The home posture q (rad): `home` if set, else the neutral posture moved inside the limits."""
        if self.home is not None:
            return self.home.copy()
        return neutral_posture(self.model)

    @property
    def num_bodies(self) -> int:
        """Number of moving bodies (Pinocchio joints other than the universe)."""
        return self.model.njoints - 1

    # --- dynamics -----------------------------------------------------------------------------
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia M(q), kg·m², symmetric (n × n)."""
        m = pin.crba(self.model, self.data, np.asarray(q, dtype=float))
        return np.triu(m) + np.triu(m, 1).T

    def coriolis_matrix(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Christoffel-consistent Coriolis matrix C(q, v), N·m·s/rad (Ṁ − 2C is skew)."""
        return pin.computeCoriolisMatrix(self.model, self.data, np.asarray(q, float),
                                         np.asarray(v, float)).copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Gravity torque g(q), N·m."""
        return pin.computeGeneralizedGravity(self.model, self.data, np.asarray(q, float)).copy()

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """τ = M(q) a + C(q, v) v + g(q) (+ armature·a), N·m, by RNEA."""
        return pin.rnea(self.model, self.data, np.asarray(q, float), np.asarray(v, float),
                        np.asarray(a, float)).copy()

    def forward_dynamics(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Joint acceleration a, rad/s², for applied torque τ (N·m), by ABA."""
        return pin.aba(self.model, self.data, np.asarray(q, float), np.asarray(v, float),
                       np.asarray(tau, float))

    # --- inertial parameters ---------------------------------------------------------------
    def standard_parameters(self) -> np.ndarray:
        """π: per body [m, m·c (3), inertia about the joint origin (xx, xy, yy, xz, yz, zz)]."""
        return np.concatenate([self.model.inertias[j].toDynamicParameters()
                               for j in range(1, self.model.njoints)])

    def with_parameters(self, pi: np.ndarray) -> "Robot":
        """A copy of this robot with standard parameters π (same kinematics and limits)."""
        pi = np.asarray(pi, dtype=float)
        if pi.shape != (10 * self.num_bodies,):
            raise ConfigError(f"parameter vector has shape {pi.shape}; "
                              f"{self.name} needs ({10 * self.num_bodies},)")
        model = self.model.copy()
        for j in range(1, model.njoints):
            model.inertias[j] = pin.Inertia.FromDynamicParameters(pi[10 * (j - 1):10 * j])
        return self._replace(model=model)

    def with_effort_limit(self, limit) -> "Robot":
        """A copy of this robot with other torque limits τ_max (N·m, one per joint, > 0)."""
        return self._replace(effort_limit=validated_torque_limit(limit, self.name,
                                                                 self.joint_names))

    def copy(self) -> "Robot":
        """An independent copy (own model and data)."""
        return self._replace()

    def _replace(self, **changes) -> "Robot":
        values = {"model": self.model.copy(), "name": self.name, "urdf_path": self.urdf_path,
                  "package_dirs": self.package_dirs, "effort_limit": self.effort_limit.copy(),
                  "home": self.home, "locked_joints": dict(self.locked_joints),
                  "source": self.source}
        values.update(changes)
        return Robot(**values)

    def __deepcopy__(self, memo) -> "Robot":
        return self.copy()


def validated_torque_limit(limit, name: str, joint_names: list[str]) -> np.ndarray:
    """τ_max as a float array: one finite value > 0 per joint, else `ConfigError`."""
    limit = np.asarray(limit, dtype=float).ravel()
    if limit.shape != (len(joint_names),):
        raise ConfigError(f"torque limit {format_vector(limit, 'N·m')} has {limit.size} "
                          f"values; {name} has {len(joint_names)} joints {joint_names}")
    if not np.all(np.isfinite(limit)) or np.any(limit <= 0):
        raise ConfigError(f"torque limit {format_vector(limit, 'N·m')} must be finite and > 0")
    return limit


def neutral_posture(model: pin.Model, margin: float = 0.1) -> np.ndarray:
    """Pinocchio's neutral q moved inside the position limits by `margin` × range (bounded joints)."""
    q = pin.neutral(model)
    lo, hi = np.array(model.lowerPositionLimit), np.array(model.upperPositionLimit)
    bounded = np.isfinite(lo) & np.isfinite(hi) & (hi - lo < 1e3) & (hi > lo)
    pad = margin * (hi - lo)
    q[bounded] = np.clip(q[bounded], lo[bounded] + pad[bounded], hi[bounded] - pad[bounded])
    return q


# --- catalog -----------------------------------------------------------------------------------
