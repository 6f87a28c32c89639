"""`AnimationOptions` and the constants of the scene (colours, loopback address, root node)."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from ...errors import ConfigError

log = logging.getLogger(__name__)


LOOPBACK = "127.0.0.1"
"""The only address the live server listens on (web page, websocket and ZMQ)."""
DEFAULT_WEB_PORT = 7000
"""First web port tried when none is given (meshcat's default); the next free one is used."""
CAMERA_FOV_DEG = 75.0
"""Vertical field of view of meshcat 0.3.2's default perspective camera, degrees."""
GHOST_RGBA = (0.10, 0.75, 0.85, 0.30)
"""Colour of the desired-trajectory ghost: translucent cyan, a hue no link or path uses."""
DEFAULT_MESH_RGBA = (0.62, 0.64, 0.68, 1.0)
"""Colour of a robot's fixed base when its URDF gives no material: mid grey."""
LINK_PALETTE = ((0.16, 0.38, 0.85), (0.95, 0.55, 0.10), (0.85, 0.15, 0.20),
                (0.95, 0.80, 0.15), (0.85, 0.25, 0.65), (0.55, 0.35, 0.20),
                (0.30, 0.30, 0.60))
"""Colours of moving links whose URDF gives no material, by joint (blue, orange, red, yellow,
pink, brown, indigo): no green (desired path), purple (tip path) or cyan (ghost)."""
RUN_PALETTE = ((0.16, 0.38, 0.85), (0.95, 0.50, 0.05), (0.80, 0.10, 0.55), (0.50, 0.30, 0.15),
               (0.85, 0.15, 0.15), (0.35, 0.35, 0.35))
"""Per-run colours of overlaid runs (arm and tip path): blue, orange, magenta, brown, red, grey."""
TIP_PATH_RGB = (0.55, 0.15, 0.75)
"""Colour of the simulated tip path (purple, solid)."""
DESIRED_PATH_RGB = (0.10, 0.60, 0.20)
"""Colour of the desired tip path (green, dashed)."""
DESIRED_PATH_DASH = 0.05
"""Dash (and gap) length of the desired tip path, as a fraction of the paths' extent."""
PATH_WIDTH = 0.010
"""Diameter of the tip paths' tubes as a fraction of the motion's extent (WebGL draws lines
one pixel wide whatever their width; at 1280 × 800 this is ≈ 5 px)."""
FLOOR_RGB = (0.90, 0.89, 0.86)
"""Colour of the floor under the arm (opaque, light warm grey)."""
FLOOR_LINE_RGB = (0.55, 0.56, 0.60)
"""Colour of the floor's grid lines (both directions)."""
MAX_RUNS = 6
"""Most runs one page shows (more would be unreadable and the page large)."""

LAYOUTS = ("side", "overlay")
"""How several runs share one page."""
ROOT = "oft"
"""Scene-tree folder holding the arm, the ghost and the paths: ``/meshcat/oft/...``."""



@dataclass(frozen=True)
class AnimationOptions:
    """How a result is turned into a meshcat scene.

    Attributes:
        fps: animation frames per second (the result is decimated to this rate), 1–60.
        max_frames: upper bound on the number of frames; longer runs get a lower frame rate so
            that the HTML file stays bounded (1800 frames ≈ 60 s at 30 frames/s).
        ghost: draw the translucent ghost of the desired trajectory.
        tip_frame: Pinocchio frame whose path is drawn (None: ``tip`` if the model has it,
            otherwise the model's last frame, e.g. ``tool0`` of the UR5).
        layout: several runs ``"side"`` by side (each arm in its URDF colours, in its own
            lane) or ``"overlay"`` (one place, each arm and tip path in its run's colour).
        max_frames applies to all runs of a page together: N runs get max_frames / N each.
    """

    fps: float = 30.0
    max_frames: int = 1800
    ghost: bool = True
    tip_frame: str | None = None
    layout: str = "side"

    def validated(self) -> "AnimationOptions":
        """Return self, or raise `ConfigError` naming the bad value."""
        if not (math.isfinite(self.fps) and 1.0 <= self.fps <= 60.0):
            raise ConfigError(f"animation frame rate {self.fps!r} frames/s is invalid; "
                              f"use a number between 1 and 60")
        if int(self.max_frames) < 2:
            raise ConfigError(f"max_frames = {self.max_frames!r} must be at least 2")
        if self.layout not in LAYOUTS:
            raise ConfigError(f"layout {self.layout!r} is invalid; use one of {list(LAYOUTS)}")
        return self
