"""A camera that frames the whole motion, placed through meshcat's scene tree."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from .options import CAMERA_FOV_DEG

log = logging.getLogger(__name__)

ASPECT = 1280 / 800
"""Width / height of the window the camera is fitted for (a laptop's browser window)."""
ELEVATION_DEG = 28.0
"""How far above the horizontal the camera looks down at the motion: both directions of the
floor's grid show, and the arm stands out against the floor."""


# --- camera ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class CameraView:
    """Where the camera is (world frame, Z up, m) and what it looks at."""

    position: np.ndarray
    target: np.ndarray
    fov_deg: float = CAMERA_FOV_DEG

    def project(self, point, width: int, height: int) -> tuple[float, float]:
        """Pixel (x right, y down) of a world point in a `width`×`height` view (three.js camera)."""
        forward = self.target - self.position
        forward = forward / np.linalg.norm(forward)
        right = np.cross(forward, [0.0, 0.0, 1.0])
        right = right / np.linalg.norm(right)
        up = np.cross(right, forward)
        rel = np.asarray(point, float) - self.position
        depth = rel @ forward
        f = 1.0 / math.tan(math.radians(self.fov_deg) / 2)
        x_ndc = f / (width / height) * (rel @ right) / depth
        y_ndc = f * (rel @ up) / depth
        return (x_ndc + 1) / 2 * width, (1 - y_ndc) / 2 * height


def fit_camera(points: np.ndarray, margin: float = 0.06, aspect: float = ASPECT,
               view_points: np.ndarray | None = None) -> CameraView:
    """A camera aimed at the middle of `points` (world, m) that sees all of them, plus
    `margin` (a fraction of their size), in a window of width/height `aspect`.

    It looks along the direction in which `view_points` (default `points`) spread least (the
    normal of a planar arm's motion plane), turned by 25° for depth and raised by
    `ELEVATION_DEG`; if that direction is vertical, it looks diagonally from above.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre = (lo + hi) / 2
    radius = float(np.linalg.norm(points - centre, axis=1).max())
    pad = margin * max(radius, 1e-3)
    direction = view_direction(points if view_points is None else view_points)
    right = np.cross(-direction, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, -direction)
    rel = points - centre
    tan_v = math.tan(math.radians(CAMERA_FOV_DEG) / 2)
    tan_h = tan_v * aspect
    # Smallest distance d at which every point is in the view cone: |x| ≤ tan·(d − depth).
    need_h = (np.abs(rel @ right) + pad) / tan_h
    need_v = (np.abs(rel @ up) + pad) / tan_v
    distance = float(np.max(rel @ direction + np.maximum(need_h, need_v)))
    distance = max(distance, 1.05 * (radius + pad))
    return CameraView(position=centre + distance * direction, target=centre)


def view_direction(points: np.ndarray) -> np.ndarray:
    """Unit vector from the motion towards the camera (see `fit_camera`)."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    _, _, vt = np.linalg.svd(points - points.mean(axis=0), full_matrices=False)
    normal = vt[-1] if len(vt) == 3 else np.array([0.0, -1.0, 0.0])
    horizontal = np.array([normal[0], normal[1], 0.0])
    if np.linalg.norm(horizontal) < 0.3:
        horizontal = np.array([1.0, -1.0, 0.0])
        elevation = math.radians(40.0)
    else:
        elevation = math.radians(ELEVATION_DEG)
    horizontal /= np.linalg.norm(horizontal)
    if horizontal[1] > 0 or (horizontal[1] == 0 and horizontal[0] < 0):
        horizontal = -horizontal  # prefer looking from −y (the two-link arm turns CCW from there)
    az = math.radians(25.0)
    c, s = math.cos(az), math.sin(az)
    horizontal = np.array([c * horizontal[0] - s * horizontal[1],
                           s * horizontal[0] + c * horizontal[1], 0.0])
    return math.cos(elevation) * horizontal + np.array([0.0, 0.0, math.sin(elevation)])


def lane_axis(direction: np.ndarray) -> np.ndarray:
    """Horizontal unit vector along which side-by-side runs are placed (the view's right)."""
    right = np.cross(-np.asarray(direction, float), [0.0, 0.0, 1.0])
    return right / np.linalg.norm(right)


def _set_camera(vis, view: CameraView) -> None:
    """Place meshcat's default camera at `view.position` and aim its orbit target at
    `view.target` (so that orbiting with the mouse turns around the motion).

    meshcat 0.3.2 has no command to move the orbit target (its controls look at the origin;
    ``set_cam_target`` came later), so the target travels as a property ``oft_target`` of the
    camera object, which oft's page (``template.html``, offline and live) hands to the orbit
    controls. The camera sits in the Y-up ``rotated`` frame under an identity
    ``/Cameras/default``: world (x, y, z) ↦ (x, z, −y). Nothing in the scene is moved.
    """
    vis.set_transform(np.eye(4))            # vis is the /meshcat folder
    vis["/Cameras/default"].set_transform(np.eye(4))
    camera = vis["/Cameras/default/rotated/<object>"]
    p, t = np.asarray(view.position, float), np.asarray(view.target, float)
    camera.set_property("position", [float(p[0]), float(p[2]), float(-p[1])])
    camera.set_property("oft_target", [float(t[0]), float(t[1]), float(t[2])])
