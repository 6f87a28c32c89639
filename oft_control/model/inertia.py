"""Load-time checks of a robot's inertial data: positive masses and physical inertias.

Imports only numpy, Pinocchio and `errors`, so `robot` can import it at module level
(the `oft check` report in `diagnostics` builds on it).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from ..errors import format_number

if TYPE_CHECKING:
    from .robot import Robot

TRIANGLE_TOL = 1e-9
"""Relative tolerance of the triangle inequality of principal moments (URDF rounding)."""


def _principal_problem(name: str, inertia: np.ndarray, point_mass_ok: bool = False) -> str | None:
    """Why a 3 × 3 rotational inertia about the centre of mass is not physical, or None.

    `point_mass_ok` accepts a zero inertia (a URDF link that is a point mass, e.g. a sensor
    frame); the merged moving bodies must be positive definite.
    """
    sym = 0.5 * (inertia + inertia.T)
    if not np.all(np.isfinite(sym)):
        return f"{name}: inertia is not finite"
    eig = np.linalg.eigvalsh(sym)
    if point_mass_ok and np.all(sym == 0):
        return None
    if eig[0] <= 0:
        return (f"{name}: inertia is not positive definite (principal moments "
                f"{', '.join(format_number(e) for e in eig)} kg·m²)")
    a, b, c = eig
    if a + b < c * (1 - TRIANGLE_TOL):
        return (f"{name}: inertia violates the triangle inequality (principal moments "
                f"{format_number(a)} + {format_number(b)} < {format_number(c)} kg·m²)")
    return None


def body_links(robot: "Robot") -> dict[int, list[str]]:
    """The URDF links rigidly moved by each Pinocchio joint (index ≥ 1), child link first."""
    out: dict[int, list[str]] = {j: [] for j in range(1, robot.model.njoints)}
    for frame in robot.model.frames:
        if frame.type == pin.FrameType.BODY and frame.parentJoint >= 1:
            out[frame.parentJoint].append(frame.name)
    return out


def inertial_problems(robot: "Robot", urdf_links: dict | None = None) -> list[str]:
    """Messages naming each link whose mass or inertia is not physical ([] when all are fine).

    Every URDF link that declares an inertial must have a finite mass ≥ 0 (kg), a finite
    centre of mass (m) and, if its mass is > 0, a positive-definite inertia (kg·m²) satisfying
    the triangle inequality; every moving body (the links a joint moves, merged by Pinocchio)
    must have positive mass and a physical inertia. `urdf_links` are yourdfpy links by name
    (checked when given).
    """
    problems = urdf_link_problems(urdf_links)
    links_of = body_links(robot)
    for j in range(1, robot.model.njoints):
        inertia = robot.model.inertias[j]
        names = links_of.get(j) or [robot.model.names[j]]
        label = f"link {names[0]!r} (moved by joint {robot.model.names[j]!r})"
        if any(p.startswith(f"link {n!r}") for p in problems for n in names):
            continue          # already reported at URDF level
        lever = np.asarray(inertia.lever, float)
        if not (np.isfinite(inertia.mass) and np.all(np.isfinite(lever))):
            problems.append(f"{label}: mass {format_number(inertia.mass)} kg and centre of mass "
                            f"must be finite")
            continue
        if not inertia.mass > 0:
            problems.append(f"{label}: mass {format_number(inertia.mass)} kg must be > 0 "
                            f"(a moving link needs mass)")
            continue
        issue = _principal_problem(label, np.array(inertia.inertia))
        if issue:
            problems.append(issue)
    return problems


def urdf_link_problems(urdf_links: dict | None) -> list[str]:
    """The URDF-level part of `inertial_problems`: a message for each yourdfpy link (by name)
    whose declared mass (kg), centre of mass (m) or inertia (kg·m²) is not physical."""
    problems: list[str] = []
    for link_name, link in (urdf_links or {}).items():
        inertial = link.inertial
        if inertial is None or inertial.mass is None:
            continue
        mass = float(inertial.mass)
        label = f"link {link_name!r}"
        if not np.isfinite(mass) or mass < 0:
            problems.append(f"{label}: mass {format_number(mass)} kg must be finite and ≥ 0")
            continue
        origin = getattr(inertial, "origin", None)
        if origin is not None and not np.all(np.isfinite(np.asarray(origin, float))):
            com = np.asarray(origin, float)[:3, 3]
            problems.append(f"{label}: centre of mass ({', '.join(format_number(c) for c in com)})"
                            f" m must be finite")
            continue
        inertia = (np.zeros((3, 3)) if inertial.inertia is None
                   else np.asarray(inertial.inertia, float))
        if mass == 0:
            if np.any(inertia != 0):
                problems.append(f"{label}: mass 0 kg with a non-zero inertia")
            continue
        issue = _principal_problem(label, inertia, point_mass_ok=True)
        if issue:
            problems.append(issue)
    return problems
