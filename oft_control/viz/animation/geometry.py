"""Pinocchio geometry of a robot as meshcat objects (arm, ghost, tip paths)."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from ...errors import RobotLoadError
from ...model.robot import Robot
from .options import DEFAULT_MESH_RGBA, FLOOR_LINE_RGB, FLOOR_RGB, LINK_PALETTE

log = logging.getLogger(__name__)


# --- geometry -------------------------------------------------------------------------------

def visual_models(robot: Robot):
    """(visual, ghost) Pinocchio geometry models of `robot`.

    The ghost uses the collision geometry when the URDF has one (coarser meshes: a smaller
    file), otherwise the visual geometry again.
    """
    import pinocchio as pin

    if robot.urdf_path is None:
        raise RobotLoadError(f"robot {robot.name!r} has no URDF file, so there is no visual "
                             f"geometry to draw")
    from ...model.urdf import geometry_xml

    dirs = [str(d) for d in robot.package_dirs] or [str(Path(robot.urdf_path).parent)]
    xml = geometry_xml(robot.urdf_path, robot.package_dirs)   # missing meshes: spheres

    def build(kind):
        return pin.buildGeomFromUrdfString(robot.model, xml, kind, package_dirs=dirs)
    try:
        visual = build(pin.GeometryType.VISUAL)
        try:
            collision = build(pin.GeometryType.COLLISION)
        except (ValueError, RuntimeError):
            collision = None
    except (ValueError, RuntimeError) as exc:
        raise RobotLoadError(f"{robot.urdf_path}: cannot load the visual geometry "
                             f"(package dirs {dirs}): {exc}") from None
    if visual.ngeoms == 0:
        raise RobotLoadError(f"{robot.urdf_path} has no <visual> geometry to draw")
    ghost = collision if collision is not None and collision.ngeoms > 0 else visual
    return visual, ghost


def _meshcat_geometry(geom_obj):
    """A meshcat geometry for one Pinocchio `GeometryObject` (primitive or triangle mesh).

    Meshes are sent as triangle arrays taken from the mesh Pinocchio already loaded (scaled by
    ``meshScale`` at load time), not as the original mesh file: DAE text is several times larger
    and its own materials would override the ghost's transparency.
    """
    import coal
    from pinocchio.visualize.meshcat_visualizer import loadMesh, loadPrimitive

    geom = geom_obj.geometry
    if isinstance(geom, coal.BVHModelBase) or isinstance(geom, coal.ConvexBase):
        return loadMesh(geom)
    if isinstance(geom, coal.ShapeBase):
        return loadPrimitive(geom_obj)
    log.warning("geometry %r (%s) cannot be drawn; skipped", geom_obj.name, type(geom).__name__)
    return None


def _colour_int(rgb) -> int:
    r, g, b = (int(round(255 * min(max(float(c), 0.0), 1.0))) for c in rgb[:3])
    return (r << 16) + (g << 8) + b


def link_colour(geom_obj) -> tuple[float, float, float, float]:
    """RGBA of one visual: its URDF ``<material>`` colour if it has one, else the palette
    colour of the joint that moves it (the fixed base: mid grey)."""
    if geom_obj.overrideMaterial:     # the URDF gave this visual a <material> colour
        r, g, b, a = (float(c) for c in geom_obj.meshColor)
        return (r, g, b, a)
    if geom_obj.parentJoint == 0:
        return DEFAULT_MESH_RGBA
    return (*LINK_PALETTE[(geom_obj.parentJoint - 1) % len(LINK_PALETTE)], 1.0)


def _add_geometry(vis, folder: str, gmodel, rgba=None, moving_only: bool = False,
                  copy_of: list | None = None) -> list:
    """Draw every object of `gmodel` under `folder` (in `link_colour`, or the moving ones in
    `rgba`; with `moving_only` not those fixed to the world, e.g. a ghost's base, which would
    only tint the arm's); return the node names in model order (None where nothing is drawn).

    `copy_of`: the nodes of the same model drawn earlier on the page (another run of the same
    robot): each object is then a copy of that node's object (property ``oft_clone``, which
    oft's page turns into a three.js clone sharing the mesh), so a page of four Panda runs
    carries the Panda's meshes once.
    """
    import meshcat.geometry as mg

    names: list = []
    for k, go in enumerate(gmodel.geometryObjects):
        if moving_only and go.parentJoint == 0:
            names.append(None)
            continue
        node = f"{folder}/{go.name}"
        colour = rgba if rgba is not None and go.parentJoint != 0 else link_colour(go)
        if copy_of is not None and copy_of[k] is not None:
            names.append(node)
            vis[node].set_property("oft_clone", json.dumps(
                {"of": f"/meshcat/{copy_of[k]}", "colour": [float(c) for c in colour]}))
            continue
        obj = _meshcat_geometry(go)
        names.append(node)
        if obj is None:
            continue
        opacity = float(colour[3])
        if isinstance(obj, mg.Object):  # a point cloud (mesh without triangles)
            vis[node].set_object(obj)
            continue
        material = mg.MeshPhongMaterial(color=_colour_int(colour), opacity=opacity,
                                        transparent=opacity < 1.0)
        if opacity < 1.0:
            material.properties["depthWrite"] = False
        vis[node].set_object(obj, material)
    return names


def _tube(points: np.ndarray, rgb, width: float, dash: float | None = None):
    """A tube of diameter `width` (m) along the polyline `points` (m), flat `rgb`; with `dash`
    (m) dashes of about `dash` (m) and gaps between them, drawn over everything (no depth test, after the
    opaque scene): where it meets the solid path, its dashes stay on top. None if < 2 points.

    WebGL ignores a line's width (one pixel always), so the paths are thin meshes instead.
    """
    import meshcat.geometry as mg

    pts = np.asarray(points, dtype=float)
    if len(pts) < 2:
        return None
    pieces = [pts]
    if dash is not None:
        # Dashes by place, not by arc length: the segments inside every other cell of a 3-D
        # checkerboard of cell `dash`. A path that retraces itself (a periodic trajectory
        # over many laps) then puts its dashes on the same places on every lap, so the gaps
        # stay open; by arc length the laps' dashes would fill each other's gaps.
        mid = (pts[:-1] + pts[1:]) / 2
        on = np.floor(mid / dash).astype(np.int64).sum(axis=1) % 2 == 0
        pieces, k = [], 0
        while k < len(on):
            if not on[k]:
                k += 1
                continue
            j = k
            while j < len(on) and on[j]:
                j += 1
            pieces.append(pts[k:j + 1])
            k = j
    vertices: list[np.ndarray] = []
    faces: list[np.ndarray] = []
    for piece in pieces:
        rings = _rings(piece, width / 2)
        base = sum(len(v) for v in vertices)
        vertices.append(rings.reshape(-1, 3))
        faces.append(_ring_faces(len(piece), rings.shape[1]) + base)
    geometry = mg.TriangularMeshGeometry(np.vstack(vertices).astype(np.float32),
                                         np.vstack(faces).astype(np.uint32))
    material = mg.MeshBasicMaterial(color=_colour_int(rgb))
    if dash is not None:
        material = mg.MeshBasicMaterial(color=_colour_int(rgb), transparent=True,
                                        depthTest=False)
    return mg.Mesh(geometry, material)


_SIDES = 6
"""Sides of a path's tube."""


def _rings(points: np.ndarray, radius: float) -> np.ndarray:
    """(P, _SIDES, 3) vertices of rings of `radius` around each point, normal to the path."""
    tangent = np.gradient(points, axis=0)
    norm = np.linalg.norm(tangent, axis=1, keepdims=True)
    tangent = np.where(norm > 0, tangent / np.where(norm > 0, norm, 1.0), [[1.0, 0.0, 0.0]])
    helper = np.where(np.abs(tangent[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    n1 = np.cross(tangent, helper)
    n1 /= np.linalg.norm(n1, axis=1, keepdims=True)
    n2 = np.cross(tangent, n1)
    ang = 2 * np.pi * np.arange(_SIDES) / _SIDES
    return (points[:, None, :] + radius * (np.cos(ang)[None, :, None] * n1[:, None, :]
                                           + np.sin(ang)[None, :, None] * n2[:, None, :]))


def _ring_faces(n_rings: int, sides: int) -> np.ndarray:
    """Triangles joining consecutive rings of `sides` vertices each."""
    i = np.arange(n_rings - 1)[:, None] * sides
    j = np.arange(sides)[None, :]
    a, b = i + j, i + (j + 1) % sides
    c, d = a + sides, b + sides
    return np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                           np.stack([b, d, c], -1).reshape(-1, 3)])


def nice_spacing(extent: float) -> float:
    """A 1-2-5 × 10^k grid spacing, m, that cuts `extent` (m) into about 10 cells."""
    raw = max(float(extent), 1e-6) / 10.0
    power = 10.0 ** np.floor(np.log10(raw))
    return float(min((m * power for m in (1.0, 2.0, 5.0, 10.0)), key=lambda s: abs(s - raw)))


def _floor(vis, node: str, centre_xy, half_size: float, z: float) -> float:
    """An opaque floor square at height `z` (m) with grid lines in both directions; returns
    the grid spacing, m."""
    import meshcat.geometry as mg

    cx, cy = (float(c) for c in centre_xy)
    spacing = nice_spacing(2 * half_size)
    half = spacing * np.ceil(half_size / spacing)
    x0, x1, y0, y1 = cx - half, cx + half, cy - half, cy + half
    corners = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], np.float32)
    quad = mg.TriangularMeshGeometry(corners, np.array([[0, 1, 2], [0, 2, 3]], np.uint32))
    vis[f"{node}/plane"].set_object(quad, mg.MeshBasicMaterial(color=_colour_int(FLOOR_RGB)))
    lift = z + 1e-3 * half                      # just above the plane: no z-fighting
    xs = np.arange(x0, x1 + spacing / 2, spacing)
    ys = np.arange(y0, y1 + spacing / 2, spacing)
    segs = [[[x, y0, lift], [x, y1, lift]] for x in xs] + [[[x0, y, lift], [x1, y, lift]]
                                                          for y in ys]
    pts = np.asarray(segs, np.float32).reshape(-1, 3)
    vis[f"{node}/grid"].set_object(mg.LineSegments(
        mg.PointsGeometry(pts.T), mg.LineBasicMaterial(color=_colour_int(FLOOR_LINE_RGB))))
    return spacing
