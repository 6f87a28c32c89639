"""Reading a URDF file before Pinocchio sees it: XML and structure validation (yourdfpy),
``package://`` mesh resolution, and the normalisation Pinocchio needs.

Every problem becomes one `RobotLoadError` line naming the file and the problem, instead of
urdfdom's C++ stderr noise followed by a bare ``ValueError``.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import RobotLoadError

log = logging.getLogger(__name__)

MOVING_TYPES = ("revolute", "continuous", "prismatic")
"""URDF joint types of a fixed-base arm (one degree of freedom each)."""
REFUSED_TYPES = ("floating", "planar")
"""URDF joint types that make a floating or multi-dof base: refused."""
UNBOUNDED = 1e300
"""Position limit written for continuous joints (Pinocchio reads it as unbounded)."""


@dataclass
class UrdfInfo:
    """What we learned from a validated URDF file.

    Attributes:
        path: the file.
        xml: the normalised XML text handed to Pinocchio (continuous → unbounded revolute,
            a missing effort written as 0).
        links: yourdfpy link objects by name (inertial data for the integrity checks).
        joint_types: URDF type of every joint, by name.
        continuous_joints: joints converted from ``continuous`` to unbounded ``revolute``.
        missing_effort: moving joints whose ``<limit>`` has no effort (set to 0).
        package_dirs: folders D such that ``package://P/x`` resolves to ``D/P/x``.
    """

    path: Path
    xml: str
    links: dict
    joint_types: dict[str, str]
    continuous_joints: list[str] = field(default_factory=list)
    missing_effort: list[str] = field(default_factory=list)
    package_dirs: tuple[Path, ...] = ()


def _fail(path: Path, problem: str) -> RobotLoadError:
    return RobotLoadError(f"{path}: {problem}")


def package_search_dirs(urdf_path: Path, extra: tuple[Path, ...] = ()) -> list[Path]:
    """Folders searched for ``package://P/...``: `extra`, the URDF's ancestors, ROS_PACKAGE_PATH."""
    dirs = [Path(d) for d in extra]
    dirs += list(Path(urdf_path).resolve().parents)
    for entry in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
        if entry:
            dirs.append(Path(entry))
    return dirs


def resolve_mesh(uri: str, urdf_path: Path, search: list[Path]) -> tuple[Path | None, Path | None]:
    """(file, package dir) for a mesh URI; file is None when it cannot be found.

    ``package://P/rest`` is looked up as ``D/P/rest`` for every search folder D (and as
    ``D/rest`` when D itself is named P); ``file://`` and plain paths are taken relative to
    the URDF's folder.
    """
    if uri.startswith("package://"):
        package, _, rest = uri[len("package://"):].partition("/")
        for d in search:
            if (d / package / rest).is_file():
                return d / package / rest, d
            if d.name == package and (d / rest).is_file():
                return d / rest, d.parent
        return None, None
    name = uri[len("file://"):] if uri.startswith("file://") else uri
    candidate = Path(name) if Path(name).is_absolute() else Path(urdf_path).parent / name
    return (candidate, None) if candidate.is_file() else (None, None)


def read_urdf(path: Path, package_dirs: tuple[Path, ...] = ()) -> UrdfInfo:
    """Parse and validate a URDF file; raise `RobotLoadError` with one clear line if it is bad."""
    from lxml import etree
    import yourdfpy

    path = Path(path)
    if not path.is_file():
        raise RobotLoadError(f"URDF file {str(path)!r} does not exist")
    try:
        tree = etree.parse(str(path), etree.XMLParser(remove_comments=True))
    except etree.XMLSyntaxError as exc:
        raise _fail(path, f"XML error: {exc}") from None
    root = tree.getroot()
    if root.tag != "robot":
        raise _fail(path, f"the root element is <{root.tag}>; a URDF starts with <robot>")

    _check_elements(path, root)
    logging.getLogger("yourdfpy").setLevel(logging.CRITICAL)
    try:
        urdf = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False,
                                  build_collision_scene_graph=False, load_collision_meshes=False)
    except Exception as exc:  # yourdfpy raises bare exceptions on bad numbers etc.
        raise _fail(path, f"not a valid URDF: {type(exc).__name__}: {exc}") from None
    links = {link.name: link for link in urdf.robot.links}
    joints = urdf.robot.joints
    for j in joints:
        if j.type in ("revolute", "prismatic") and j.limit is not None:
            absent = [a for a in ("lower", "upper") if getattr(j.limit, a) is None]
            if absent:
                raise _fail(path, f"joint {j.name!r}: <limit> has no {' or '.join(absent)} "
                                  f"attribute (a {j.type} joint needs lower and upper)")
            if not float(j.limit.lower) <= float(j.limit.upper):
                raise _fail(path, f"joint {j.name!r}: <limit> lower = {j.limit.lower} must not "
                                  f"exceed upper = {j.limit.upper}")
    errors: list = []
    urdf.validate(validation_fn=lambda errs: errors.extend(errs) or not errs)
    # A missing effort/velocity is handled as a missing effort limit (refused unless supplied).
    errors = [e for e in errors if "<limit>" not in str(e)]
    if errors:
        raise _fail(path, f"not a valid URDF: {errors[0]}")
    if not links:
        raise _fail(path, "the URDF has no <link>")
    parent_of: dict[str, str] = {}
    for j in joints:
        for role, link in (("parent", j.parent), ("child", j.child)):
            if link not in links:
                raise _fail(path, f"joint {j.name!r}: {role} link {link!r} does not exist "
                                  f"(links: {sorted(links)})")
        if j.child in parent_of:
            raise _fail(path, f"link {j.child!r} is the child of two joints "
                              f"({parent_of[j.child]!r} and {j.name!r})")
        parent_of[j.child] = j.name
        if j.type in REFUSED_TYPES:
            raise _fail(path, f"joint {j.name!r} is {j.type!r}: oft_control is for fixed-base "
                              f"arms with revolute/prismatic/continuous joints")
        if j.type in ("revolute", "prismatic") and j.limit is None:
            raise _fail(path, f"joint {j.name!r} is {j.type} but has no <limit> element "
                              f"(needs lower, upper, effort, velocity)")
    roots = [name for name in links if name not in parent_of]
    if len(roots) != 1:
        raise _fail(path, f"the links must form one tree; roots found: {roots}")
    children: dict[str, list[str]] = {}
    for j in joints:
        children.setdefault(j.parent, []).append(j.child)
    reached, stack = set(), [roots[0]]
    while stack:
        link = stack.pop()
        reached.add(link)
        stack.extend(c for c in children.get(link, []) if c not in reached)
    if len(reached) != len(links):
        raise _fail(path, f"links {sorted(set(links) - reached)} are not connected to the root "
                          f"link {roots[0]!r} (a cycle or a detached chain)")
    for j in joints:
        if j.type in MOVING_TYPES and not np.linalg.norm(np.asarray(j.axis, float)) > 0:
            raise _fail(path, f"joint {j.name!r}: axis {np.asarray(j.axis).tolist()} is zero")

    search = package_search_dirs(path, package_dirs)
    found_dirs: list[Path] = [Path(d) for d in package_dirs]
    for link in urdf.robot.links:
        for kind, elements in (("visual", link.visuals), ("collision", link.collisions)):
            for element in elements:
                mesh = element.geometry.mesh if element.geometry is not None else None
                if mesh is None:
                    continue
                file, pkg_dir = resolve_mesh(mesh.filename, path, search)
                if file is None:
                    raise _fail(path, f"link {link.name!r}: {kind} mesh {mesh.filename!r} not "
                                      f"found (searched package folders: "
                                      f"{[str(d) for d in search[:4]]}…; pass package_dirs)")
                if pkg_dir is not None and pkg_dir not in found_dirs:
                    found_dirs.append(pkg_dir)

    continuous, missing_effort = _normalise(root)
    xml = etree.tostring(root, encoding="unicode")
    return UrdfInfo(path.resolve(), xml, links, {j.name: j.type for j in joints}, continuous,
                    missing_effort, tuple(found_dirs) or (path.resolve().parent,))


_NUMBERS = {"origin": {"xyz": 3, "rpy": 3}, "axis": {"xyz": 3}, "mass": {"value": 1},
            "inertia": {k: 1 for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")},
            "limit": {"lower": 1, "upper": 1, "effort": 1, "velocity": 1}}


def _check_elements(path: Path, root) -> None:
    """Required names and elements, unique names, and well-formed numbers, naming the element."""
    if not root.get("name"):
        raise _fail(path, "the <robot> element has no name attribute")
    seen: dict[str, set] = {"link": set(), "joint": set()}
    for kind in ("link", "joint"):
        for element in root.findall(kind):
            name = element.get("name")
            if not name:
                raise _fail(path, f"a <{kind}> (line {element.sourceline}) has no name attribute")
            if name in seen[kind]:
                raise _fail(path, f"{kind} name {name!r} is used twice (line {element.sourceline})")
            seen[kind].add(name)
            owner = f"{kind} {name!r}"
            if kind == "joint":
                kinds = MOVING_TYPES + REFUSED_TYPES + ("fixed",)
                if element.get("type") not in kinds:
                    raise _fail(path, f"{owner}: type {element.get('type')!r} is not a URDF "
                                      f"joint type {list(kinds)}")
                for role in ("parent", "child"):
                    tag = element.find(role)
                    if tag is None or not tag.get("link"):
                        raise _fail(path, f"{owner} has no <{role} link=\"…\"/> element")
            for tag, attributes in _NUMBERS.items():
                for sub in element.iter(tag):
                    for attribute, count in attributes.items():
                        text = sub.get(attribute)
                        if text is None:
                            continue
                        try:
                            values = [float(x) for x in text.split()]
                        except ValueError:
                            values = []
                        if len(values) != count:
                            raise _fail(path, f"{owner}: <{tag} {attribute}=\"{text}\"> needs "
                                              f"{count} number{'s' if count > 1 else ''} "
                                              f"(line {sub.sourceline})")


def _normalise(root) -> tuple[list[str], list[str]]:
    """Rewrite continuous joints as unbounded revolute joints, fill a missing effort with 0."""
    from lxml import etree

    continuous, missing = [], []
    for joint in root.findall("joint"):
        kind, name = joint.get("type"), joint.get("name")
        if kind not in MOVING_TYPES:
            continue
        limit = joint.find("limit")
        if kind == "continuous":
            continuous.append(name)
            joint.set("type", "revolute")
            if limit is None:
                limit = etree.SubElement(joint, "limit")
            limit.set("lower", f"{-UNBOUNDED:g}")
            limit.set("upper", f"{UNBOUNDED:g}")
        effort = limit.get("effort")
        try:
            usable = effort is not None and math.isfinite(float(effort))
        except ValueError:
            usable = True            # a malformed number: let the parser name it
        if not usable:               # missing or inf/nan: refused later unless supplied
            missing.append(name)
            limit.set("effort", "0")
        if limit.get("velocity") is None:
            limit.set("velocity", "0")
    return continuous, missing


@contextlib.contextmanager
def captured_stderr():
    """Redirect the process's file descriptor 2 (C++ stderr of urdfdom) into a buffer.

    Yields a list that holds the captured text after the block.
    """
    captured: list[str] = []
    try:
        fd = os.dup(2)
    except OSError:           # no real stderr (embedded interpreter): nothing to silence
        yield captured
        return
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        try:
            os.dup2(tmp.fileno(), 2)
            yield captured
        finally:
            os.dup2(fd, 2)
            os.close(fd)
            tmp.seek(0)
            captured.append(tmp.read().decode("utf-8", "replace"))


def first_error_line(stderr_text: str) -> str:
    """The first ``Error:`` line urdfdom printed (without the source location), or ''."""
    for line in stderr_text.splitlines():
        line = line.strip()
        if line.startswith("Error:"):
            return line[len("Error:"):].strip()
    return ""


def check_finite_limits(values: np.ndarray) -> np.ndarray:
    """Indices of effort limits that are not usable: 0, negative, non-finite or ≥ 1e30 N·m."""
    values = np.asarray(values, dtype=float)
    return np.flatnonzero(~np.isfinite(values) | (values <= 0) | (values >= 1e30))
