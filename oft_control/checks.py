"""Integrity checks of a robot model: at load time (masses, inertias) and the `oft check` report.

The report compares independent computations, each with its figure and a pass/fail verdict:
Y_full·π vs RNEA, the base-parameter reduction (count, conditioning, Y_base·θ_base = RNEA),
Ṁ − 2C skew-symmetry, Ẏ_d vs a central time difference along the default trajectory, and the
gravity bound sup_q |g_i(q)| vs the effort limit per joint (a warning only: then only some
postures can be held).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .robot import Robot

log = logging.getLogger(__name__)

TRIANGLE_TOL = 1e-9
"""Relative tolerance of the triangle inequality of principal moments (URDF rounding)."""


@dataclass(frozen=True)
class CheckRow:
    """One line of the report: the check, its figure, the threshold and the verdict.

    ``status`` is ``pass``, ``FAIL`` or ``warn`` (a warning does not fail the report).
    """

    name: str
    figure: str
    threshold: str
    status: str
    detail: str = ""


@dataclass
class CheckReport:
    """All rows of `check_robot`; ``passed`` is False when any row failed."""

    robot: str
    rows: list[CheckRow]

    @property
    def passed(self) -> bool:
        return all(r.status != "FAIL" for r in self.rows)

    def format(self) -> str:
        """A plain-text table (one row per check, then the details of failures and warnings)."""
        head = ("check", "figure", "threshold", "result")
        table = [head] + [(r.name, r.figure, r.threshold, r.status) for r in self.rows]
        widths = [max(len(row[i]) for row in table) for i in range(4)]
        lines = [f"oft check {self.robot}"]
        for k, row in enumerate(table):
            lines.append("  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip())
            if k == 0:
                lines.append("  ".join("-" * w for w in widths))
        notes = [f"{r.status}: {r.name}: {r.detail}" for r in self.rows
                 if r.detail and r.status != "pass"]
        lines += notes
        lines.append("result: " + ("PASS" if self.passed else "FAIL"))
        return "\n".join(lines)


# --- load-time checks -----------------------------------------------------------------------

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
                f"{', '.join(f'{e:.4g}' for e in eig)} kg·m²)")
    a, b, c = eig
    if a + b < c * (1 - TRIANGLE_TOL):
        return (f"{name}: inertia violates the triangle inequality (principal moments "
                f"{a:.4g} + {b:.4g} < {c:.4g} kg·m²)")
    return None


def body_links(robot: Robot) -> dict[int, list[str]]:
    """The URDF links rigidly moved by each Pinocchio joint (index ≥ 1), child link first."""
    out: dict[int, list[str]] = {j: [] for j in range(1, robot.model.njoints)}
    for frame in robot.model.frames:
        if frame.type == pin.FrameType.BODY and frame.parentJoint >= 1:
            out[frame.parentJoint].append(frame.name)
    return out


def inertial_problems(robot: Robot, urdf_links: dict | None = None) -> list[str]:
    """Messages naming each link whose mass or inertia is not physical ([] when all are fine).

    Every URDF link that declares an inertial must have mass ≥ 0 and, if its mass is > 0, a
    positive-definite inertia satisfying the triangle inequality; every moving body (the links
    a joint moves, merged by Pinocchio) must have positive mass and a physical inertia.
    `urdf_links` are yourdfpy links by name (checked when given).
    """
    problems: list[str] = []
    links_of = body_links(robot)
    for link_name, link in (urdf_links or {}).items():
        inertial = link.inertial
        if inertial is None or inertial.mass is None:
            continue
        mass = float(inertial.mass)
        label = f"link {link_name!r}"
        if not np.isfinite(mass) or mass < 0:
            problems.append(f"{label}: mass {mass:g} kg must be ≥ 0")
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
    for j in range(1, robot.model.njoints):
        inertia = robot.model.inertias[j]
        names = links_of.get(j) or [robot.model.names[j]]
        label = f"link {names[0]!r} (moved by joint {robot.model.names[j]!r})"
        if any(p.startswith(f"link {names[0]!r}") for p in problems):
            continue          # already reported at URDF level
        if not inertia.mass > 0:
            problems.append(f"{label}: mass {inertia.mass:g} kg must be > 0 "
                            f"(a moving link needs mass)")
            continue
        issue = _principal_problem(label, np.array(inertia.inertia))
        if issue:
            problems.append(issue)
    return problems
