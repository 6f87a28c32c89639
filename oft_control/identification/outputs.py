"""What `oft identify` writes for the rest of oft: a plant URDF with the identified link
inertias (`oft run --plant-urdf`, ``[plant] urdf``), the identified friction and armature as a
``[plant]`` TOML table and as `oft run` plant options, and θ̂(0) for the controller's
regressor (`oft run --theta0-file`, ``[simulation] theta0_file``).

The URDF is the catalogue file with every moving joint's child link given the identified
inertia of its Pinocchio body (which holds the links welded to it by fixed or locked joints:
those lose their ``<inertial>``, and locked joints become fixed), and every mesh URI replaced
by the absolute path it resolves to, so the copy loads from any folder.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..model.friction_terms import COEFFICIENTS
from ..model.robot import Robot

THETA0_FORMAT = "oft-theta0/1"
"""The ``format`` entry of a θ̂(0) file (JSON: robot, parameter_names, theta)."""


def _write_new(path: Path, text: str) -> Path:
    """Write `text` to a new file (refused when it exists), complete or not at all."""
    if path.exists():
        raise ConfigError(f"{path} exists; oft writes only new files", where=str(path))
    tmp = path.with_name(f".{path.name}.partial")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path


def identified_urdf_text(robot: Robot, parameters: np.ndarray) -> str:
    """The URDF text of `robot`'s file with the standard parameters π (10 per body)."""
    import xml.etree.ElementTree as ElementTree

    import pinocchio as pin

    from ..model.urdf_paths import package_search_dirs, resolve_mesh

    if robot.urdf_path is None:
        raise ConfigError(f"{robot.name} was not loaded from a URDF file; no URDF to write")
    tree = ElementTree.parse(robot.urdf_path)
    root = tree.getroot()
    joints = {j.get("name"): j for j in root.iter("joint")}
    links = {link.get("name"): link for link in root.iter("link")}
    children: dict[str, list[tuple[str | None, str]]] = {}   # parent → (joint, child link)
    for j in joints.values():
        children.setdefault(_joint_link(j, "parent", robot.urdf_path), []).append(
            (j.get("name"), _joint_link(j, "child", robot.urdf_path)))
    for name in robot.locked_joints:
        joints[name].set("type", "fixed")
        for tag in ("limit", "axis", "mimic", "dynamics", "safety_controller", "calibration"):
            for element in joints[name].findall(tag):
                joints[name].remove(element)
    moving = set(robot.joint_names)
    for k, name in enumerate(robot.joint_names):
        child = _joint_link(joints[name], "child", robot.urdf_path)
        link = links[child]
        _set_inertial(link, pin.Inertia.FromDynamicParameters(parameters[10 * k:10 * k + 10]))
        for welded in _welded_links(child, children, moving):
            for element in links[welded].findall("inertial"):
                links[welded].remove(element)
    search = package_search_dirs(Path(robot.urdf_path), tuple(robot.package_dirs))
    for mesh in root.iter("mesh"):
        file, _ = resolve_mesh(mesh.get("filename", ""), Path(robot.urdf_path), search)
        if file is not None:
            mesh.set("filename", str(Path(file).resolve()))
    return ElementTree.tostring(root, encoding="unicode")


def _joint_link(joint, tag: str, path) -> str:
    """The link named by a URDF joint's <parent> or <child> element (`path`: the file)."""
    element = joint.find(tag)
    link = None if element is None else element.get("link")
    if link is None:
        raise ConfigError(f"{path}: URDF joint {joint.get('name')!r} has no "
                          f"<{tag} link=\"…\"/>; every joint names its parent and child link",
                          where=str(path), value=joint.get("name"))
    return link


def _welded_links(link: str, children: dict[str, list[tuple[str | None, str]]],
                  moving: set[str]) -> list[str]:
    """Links below `link` through non-moving joints only (merged into its body); `children`
    maps a link to its (joint name, child link) pairs."""
    out, stack = [], [link]
    while stack:
        for joint, child in children.get(stack.pop(), []):
            if joint not in moving:
                out.append(child)
                stack.append(child)
    return out


def _set_inertial(link, inertia) -> None:
    import xml.etree.ElementTree as ElementTree

    for element in link.findall("inertial"):
        link.remove(element)
    inertial = ElementTree.SubElement(link, "inertial")
    c = np.asarray(inertia.lever, float)
    ElementTree.SubElement(inertial, "origin", xyz=" ".join(f"{v:.12g}" for v in c),
                           rpy="0 0 0")
    ElementTree.SubElement(inertial, "mass", value=f"{float(inertia.mass):.12g}")
    i = np.asarray(inertia.inertia, float)
    ElementTree.SubElement(inertial, "inertia", ixx=f"{i[0, 0]:.12g}", ixy=f"{i[0, 1]:.12g}",
                           ixz=f"{i[0, 2]:.12g}", iyy=f"{i[1, 1]:.12g}", iyz=f"{i[1, 2]:.12g}",
                           izz=f"{i[2, 2]:.12g}")


def write_identified_urdf(path, robot: Robot, parameters) -> Path:
    """Write `identified_urdf_text` to a new file."""
    return _write_new(Path(path), identified_urdf_text(robot, np.asarray(parameters, float)))


def plant_table(urdf: str | None, friction, armature) -> str:
    """A ``[plant]`` TOML table: the plant URDF, viscous + Coulomb friction, armature."""
    lines = ["[plant]"]
    if urdf:
        lines.append(f"urdf = {json.dumps(str(urdf))}")
    if friction is not None:
        lines.append(f"friction_model = {json.dumps(friction.model)}")
        for c in COEFFICIENTS.values():                   # [plant] keys of the table
            value = _one_if_shared(c, getattr(friction, c.name))
            if value is not None:
                lines.append(f"{c.key} = " + (f"{value:.6g}" if isinstance(value, float)
                                              else _toml_list(value)))
    if armature is not None:
        lines.append(f"armature = {_toml_list(armature)}")
    return "\n".join(lines) + "\n"


def run_options(urdf: str | None, friction, armature) -> str:
    """The same plant as `oft run` options."""
    parts = []
    if urdf:
        parts.append(f"--plant-urdf {urdf}")
    if friction is not None:
        parts.append(f"--friction-model {friction.model}")
        for c in COEFFICIENTS.values():                   # the flags of the table
            value = _one_if_shared(c, getattr(friction, c.name))
            if value is not None:
                parts.append(f"{c.flag} " + ",".join(f"{v:.6g}" for v in np.ravel(value)))
    if armature is not None:
        parts.append("--armature " + ",".join(f"{v:.6g}" for v in armature))
    return " ".join(parts)


def _one_if_shared(coefficient, value: np.ndarray | None) -> float | np.ndarray | None:
    """One number for a coefficient that may be shared (ε) when every joint has the same."""
    if value is None or not coefficient.shared:
        return value
    flat = np.ravel(value)
    return float(flat[0]) if np.all(flat == flat[0]) else value


def _toml_list(values) -> str:
    return "[" + ", ".join(f"{float(v):.6g}" for v in np.asarray(values).ravel()) + "]"


def theta0_document(robot: Robot, identified: Robot, source: str = "", friction=None,
                    armature=None) -> dict:
    """θ̂(0) of the controller's regressor for `robot` (the regressor `oft run` builds),
    evaluated on the identified robot, then the identified friction and rotor inertia as the
    friction columns' entries (``<joint>.viscous`` N·m·s/rad, ``<joint>.coulomb`` N·m,
    ``<joint>.rotor_inertia`` kg·m²; `oft run --adapt-friction` starts from them):
    {format, robot, parameter_names, theta, coulomb_smoothing, source}.

    Args:
        friction: the identified `JointFriction` (viscous and/or Coulomb) or None.
        armature: the identified J_m per joint, kg·m², or None.
    """
    from ..experiments.run_spec import controller_regressor
    from ..regressor.friction import columns_estimating

    regressor = controller_regressor(robot)
    if getattr(regressor, "include_armature", False):   # J_m is a column of θ itself: the
        identified = identified.copy()                     # fit's, not the catalogue's
        identified.model.armature[:] = 0.0 if armature is None else np.asarray(armature, float)
    doc: dict = {"format": THETA0_FORMAT, "robot": robot.name}
    augmented = columns_estimating(regressor, friction, armature)
    if augmented is None:
        names, theta = regressor.parameter_names, regressor.true_parameters(identified)
    else:
        names = augmented.parameter_names
        theta = augmented.true_parameters(identified, friction, armature=(
            np.zeros(robot.nv) if armature is None else armature))
        if augmented.coulomb:
            doc["coulomb_smoothing"] = augmented.coulomb_smoothing
    doc.update(parameter_names=list(names), theta=[float(v) for v in theta], source=source)
    return doc


def adapt_friction_options(doc: dict) -> str:
    """The `oft run` options that adapt the friction columns a θ̂(0) document gives, starting
    from its values ("" when it gives none)."""
    from ..regressor.friction import columns_named

    columns = columns_named(doc.get("parameter_names", []))
    if not columns:
        return ""
    return f"--adapt-friction {'+'.join(columns)}"


def write_theta0_file(path, robot: Robot, identified: Robot, source: str = "", friction=None,
                      armature=None) -> Path:
    """Write `theta0_document` as JSON to a new file."""
    return _write_new(Path(path), json.dumps(
        theta0_document(robot, identified, source, friction, armature), indent=1) + "\n")
