"""Pinocchio geometry of a robot as meshcat objects (arm, ghost, tip paths)."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from ...errors import RobotLoadError
from ...model.robot import Robot

log = logging.getLogger(__name__)
from .options import DEFAULT_MESH_RGBA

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


def _add_geometry(vis, folder: str, gmodel, rgba=None) -> list[str]:
    """Draw every object of `gmodel` under `folder`; return the node names in model order."""
    import meshcat.geometry as mg

    names = []
    for go in gmodel.geometryObjects:
        obj = _meshcat_geometry(go)
        node = f"{folder}/{go.name}"
        names.append(node)
        if obj is None:
            continue
        if rgba is not None:
            colour = rgba
        elif go.overrideMaterial:     # the URDF gave this visual a <material> colour
            colour = go.meshColor
        else:                         # none given: Pinocchio's near-white would vanish on white
            colour = DEFAULT_MESH_RGBA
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


def _line(points: np.ndarray, rgb, dash: float | None = None) -> object:
    """A polyline through `points` (m); with `dash` (m) a dashed one drawn over everything
    (no depth test, rendered after the opaque scene): where it coincides with another path,
    its dashes stay on top and the other path shows in the gaps."""
    import meshcat.geometry as mg

    pts = np.asarray(points, dtype=np.float32)
    if dash is None or len(pts) < 2:
        return mg.Line(mg.PointsGeometry(pts.T), mg.LineBasicMaterial(color=_colour_int(rgb)))
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    on = np.floor(arc[:-1] / dash) % 2 == 0
    segments = np.stack([pts[:-1][on], pts[1:][on]], axis=1).reshape(-1, 3)
    material = mg.LineBasicMaterial(color=_colour_int(rgb), transparent=True, depthTest=False)
    return mg.LineSegments(mg.PointsGeometry(segments.T), material)
