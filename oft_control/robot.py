"""`Robot`: a typed facade over a Pinocchio model and data, and `load_robot` to get one.

All quantities are in SI units: q in rad, v in rad/s, a in rad/s², τ in N·m.
"""

from __future__ import annotations

import copy
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from .errors import ConfigError, RobotLoadError, format_vector

log = logging.getLogger(__name__)

URDF_DIR = Path(__file__).resolve().parents[1] / "urdf"
"""Folder of the URDF files bundled with oft_control (``two_link`` …)."""


@dataclass
class Robot:
    """A fixed-base arm: Pinocchio model + data with snake_case dynamics helpers.

    Attributes:
        model: the Pinocchio model (owned; do not share its ``data`` across threads).
        name: a short name (``two_link``, ``ur5``, or the URDF file stem).
        urdf_path: the URDF the model came from, if any (used by the animation).
        package_dirs: folders that resolve ``package://`` mesh URIs of that URDF.
        effort_limit: τ_max per joint, N·m (a copy; the model's own limits are not used afterwards).
    """

    model: pin.Model
    name: str
    urdf_path: Path | None = None
    package_dirs: tuple[Path, ...] = ()
    effort_limit: np.ndarray = field(default=None)  # type: ignore[assignment]
    data: pin.Data = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.effort_limit is None:
            self.effort_limit = np.array(self.model.effortLimit, dtype=float)
        self.effort_limit = np.asarray(self.effort_limit, dtype=float).copy()
        if self.effort_limit.shape != (self.model.nv,):
            raise ConfigError(
                f"effort limit {format_vector(self.effort_limit, 'N·m')} has "
                f"{self.effort_limit.size} values; {self.name} has {self.model.nv} joints")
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
        return Robot(model, self.name, self.urdf_path, self.package_dirs, self.effort_limit)

    def with_effort_limit(self, limit) -> "Robot":
        """A copy of this robot with other torque limits τ_max (N·m, one per joint, > 0)."""
        limit = np.asarray(limit, dtype=float).ravel()
        if limit.shape != (self.nv,):
            raise ConfigError(f"torque limit {format_vector(limit, 'N·m')} has {limit.size} "
                              f"values; {self.name} has {self.nv} joints {self.joint_names}")
        if not np.all(np.isfinite(limit)) or np.any(limit <= 0):
            raise ConfigError(f"torque limit {format_vector(limit, 'N·m')} must be finite and > 0")
        return Robot(self.model.copy(), self.name, self.urdf_path, self.package_dirs, limit)

    def copy(self) -> "Robot":
        """An independent copy (own model and data)."""
        return Robot(self.model.copy(), self.name, self.urdf_path, self.package_dirs,
                     self.effort_limit.copy())

    def __deepcopy__(self, memo) -> "Robot":
        return self.copy()


def bundled_robot_names() -> list[str]:
    """Names of the URDF files shipped in ``urdf/`` (without the extension)."""
    return sorted(p.stem for p in URDF_DIR.glob("*.urdf"))


def load_urdf(path: Path, name: str | None = None, package_dirs: tuple[Path, ...] = ()) -> Robot:
    """Load a fixed-base arm from a URDF file."""
    path = Path(path)
    if not path.is_file():
        raise RobotLoadError(f"URDF file {str(path)!r} does not exist")
    try:
        model = pin.buildModelFromUrdf(str(path))
    except (ValueError, RuntimeError) as exc:
        raise RobotLoadError(f"{path}: Pinocchio could not build a model: {exc}") from None
    return Robot(model, name or path.stem, path.resolve(), tuple(package_dirs) or (path.resolve().parent,))


def load_robot(spec: str | Path) -> Robot:
    """Load a robot by bundled name (``two_link``) or by URDF path."""
    text = str(spec)
    if text in bundled_robot_names():
        return load_urdf(URDF_DIR / f"{text}.urdf", text)
    if text.endswith(".urdf") or Path(text).is_file():
        return load_urdf(Path(text))
    raise RobotLoadError(f"unknown robot {text!r}: valid are the bundled names "
                         f"{bundled_robot_names()} or a path to a .urdf file")
