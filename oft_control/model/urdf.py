"""Reading a URDF file before Pinocchio sees it: XML and structure validation (the element
rules of `urdf_checks`, then yourdfpy), ``package://`` mesh resolution (`urdf_paths`), and the
normalisation Pinocchio needs.

Every problem becomes one `RobotLoadError` line naming the file and the problem, instead of
urdfdom's C++ stderr noise followed by a bare ``ValueError``.
"""

from __future__ import annotations

import contextlib
import io
import logging
import math
import os
import stat
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import RobotLoadError, format_number
from .urdf_checks import MOVING_TYPES, REFUSED_TYPES, _check_elements, _fail, mimic_joints
from .urdf_paths import package_search_dirs, resolve_mesh, ros_package_path

log = logging.getLogger(__name__)

UNBOUNDED = 1e300
"""Position limit written for continuous joints (Pinocchio reads it as unbounded)."""
UNBOUNDED_EFFORT = 1e30
"""An effort limit ≥ this (N·m) counts as unbounded, i.e. not a usable torque limit."""
MAX_URDF_BYTES = 100 * 2 ** 20
"""Largest URDF file read (100 MiB); meshes are separate files and not counted."""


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
        mimic_joints: moving joints with a ``<mimic>`` and what they mimic (refused by the
            loader unless locked: the plant has one independent coordinate per joint).
        unusable_effort: moving joints whose effort is missing, not finite, ≤ 0 or unbounded,
            with what the file says (``missing``, ``nan``, ``-5 N·m`` …); all are set to 0.
        package_dirs: folders D such that ``package://P/x`` resolves to ``D/P/x``.
        missing_meshes: visual and collision meshes that were not found (``link 'l': visual
            mesh 'package://…'``): a warning, since the dynamics do not need them.
    """

    path: Path
    xml: str
    links: dict
    joint_types: dict[str, str]
    continuous_joints: list[str] = field(default_factory=list)
    missing_effort: list[str] = field(default_factory=list)
    package_dirs: tuple[Path, ...] = ()
    unusable_effort: dict[str, str] = field(default_factory=dict)
    mimic_joints: dict[str, str] = field(default_factory=dict)
    missing_meshes: list[str] = field(default_factory=list)


def read_urdf(path: Path, package_dirs: tuple[Path, ...] = (), warn: bool = True,
              use_cache: bool = False) -> UrdfInfo:
    """Parse and validate a URDF file; raise `RobotLoadError` with one clear line if it is bad.

    Meshes that are not found are listed in `UrdfInfo.missing_meshes` and, with `warn`,
    logged as one warning (the dynamics do not need them). With `use_cache`, the yourdfpy
    checks of a file whose bytes passed them before are skipped (`model.urdf_cache`; its
    `UrdfInfo.links` is then empty: the URDF-level inertia check found nothing)."""
    from lxml import etree

    from .urdf_cache import load_verdict, store_verdict, verdict_key

    path = Path(path)
    data = _read_bytes(path)
    parser = etree.XMLParser(remove_comments=True, resolve_entities=False, no_network=True)
    try:
        root = etree.fromstring(data, parser, base_url=str(path))
    except etree.XMLSyntaxError as exc:
        raise _fail(path, f"XML error: {_one_line(exc)}") from None
    except ValueError as exc:     # e.g. a Unicode string with an encoding declaration
        raise _fail(path, f"XML error: {_one_line(exc)}") from None
    if root is None:
        raise _fail(path, "XML error: the file holds no element")
    if root.tag != "robot":
        raise _fail(path, f"the root element is <{root.tag}>; a URDF starts with <robot>")

    _check_elements(path, root)
    key = verdict_key(data) if use_cache else None
    verdict = load_verdict(key) if key is not None else None
    if verdict is None:
        links, joint_types, meshes = _yourdfpy_checks(path, data)
        if key is not None:
            from .inertia import urdf_link_problems
            if not urdf_link_problems(links):
                store_verdict(key, joint_types, meshes)
    else:
        links, joint_types = {}, verdict["joint_types"]
        meshes = [tuple(m) for m in verdict["meshes"]]

    search = package_search_dirs(path, package_dirs)
    declared = tuple(Path(d) for d in package_dirs) + tuple(ros_package_path())
    found_dirs: list[Path] = [Path(d) for d in package_dirs]
    missing_meshes: list[str] = []
    for link_name, kind, filename in meshes:
        file, pkg_dir = resolve_mesh(filename, path, search, declared)
        if file is None:
            missing_meshes.append(f"link {link_name!r}: {kind} mesh {filename!r}")
        if pkg_dir is not None and pkg_dir not in found_dirs:
            found_dirs.append(pkg_dir)
    if missing_meshes and warn:
        more = f" (and {len(missing_meshes) - 3} more)" if len(missing_meshes) > 3 else ""
        log.warning("%s: %s not found (searched %s…; give the package folder with "
                    "--package-dir DIR or package_dirs=); meshes are not needed for the "
                    "dynamics: the animation draws a placeholder", path,
                    "; ".join(missing_meshes[:3]) + more, [str(d) for d in search[:4]])

    mimics = mimic_joints(root)
    continuous, unusable = _normalise(root)
    xml = etree.tostring(root, encoding="unicode")
    missing = [name for name, what in unusable.items() if what == "missing"]
    return UrdfInfo(path.resolve(), xml, links, joint_types, continuous,
                    missing, tuple(found_dirs) or (path.resolve().parent,), unusable, mimics,
                    missing_meshes)


def _yourdfpy_checks(path: Path, data: bytes) -> tuple[dict, dict[str, str],
                                                       list[tuple[str, str, str]]]:
    """The yourdfpy part of `read_urdf`: (links by name, joint types by name, the (link,
    visual|collision, file name) of every mesh); `RobotLoadError` when the file is bad."""
    import yourdfpy

    logging.getLogger("yourdfpy").setLevel(logging.CRITICAL)
    try:
        urdf = yourdfpy.URDF.load(io.BytesIO(data), build_scene_graph=False, load_meshes=False,
                                  build_collision_scene_graph=False, load_collision_meshes=False)
    except Exception as exc:  # yourdfpy raises bare exceptions on bad numbers etc.
        raise _fail(path, f"not a valid URDF: {type(exc).__name__}: {_one_line(exc)}") from None
    links = {link.name: link for link in urdf.robot.links}
    joints = urdf.robot.joints
    for j in joints:
        if j.type in ("revolute", "prismatic") and j.limit is not None:
            absent = [a for a in ("lower", "upper") if getattr(j.limit, a) is None]
            if absent:
                raise _fail(path, f"joint {j.name!r}: <limit> has no {' or '.join(absent)} "
                                  f"attribute (a {j.type} joint needs lower and upper)")
            if not float(j.limit.lower) <= float(j.limit.upper):
                raise _fail(path, f"joint {j.name!r}: <limit> lower = "
                                  f"{format_number(j.limit.lower)} must not exceed upper = "
                                  f"{format_number(j.limit.upper)}")
    errors: list = []

    def collect(errs: list) -> bool:       # yourdfpy's validation_fn: True when valid
        errors.extend(errs)
        return not errs

    urdf.validate(validation_fn=collect)
    # A missing effort/velocity is handled as a missing effort limit (refused unless supplied).
    errors = [e for e in errors if "<limit>" not in str(e)]
    if errors:
        raise _fail(path, f"not a valid URDF: {_one_line(errors[0])}")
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
            axis = ", ".join(format_number(a) for a in np.asarray(j.axis, float))
            raise _fail(path, f"joint {j.name!r}: axis ({axis}) is zero; a {j.type} joint "
                              f"needs a non-zero axis")

    meshes: list[tuple[str, str, str]] = []
    for link in urdf.robot.links:
        for kind, elements in (("visual", link.visuals), ("collision", link.collisions)):
            for element in elements:
                mesh = element.geometry.mesh if element.geometry is not None else None
                if mesh is not None:
                    meshes.append((link.name, kind, mesh.filename))
    return links, {j.name: j.type for j in joints}, meshes


def _read_bytes(path: Path) -> bytes:
    """The bytes of a URDF file, or a `RobotLoadError` saying what the path is instead."""
    try:
        info = path.stat()
    except FileNotFoundError:
        raise RobotLoadError(f"URDF file {str(path)!r} does not exist") from None
    except OSError as exc:
        raise RobotLoadError(f"URDF file {str(path)!r} cannot be accessed: "
                             f"{exc.strerror or exc}") from None
    if stat.S_ISDIR(info.st_mode):
        raise RobotLoadError(f"URDF path {str(path)!r} is a directory, not a file")
    if not stat.S_ISREG(info.st_mode):
        kind = ("a FIFO (named pipe)" if stat.S_ISFIFO(info.st_mode) else
                "a socket" if stat.S_ISSOCK(info.st_mode) else
                "a device" if stat.S_ISCHR(info.st_mode) or stat.S_ISBLK(info.st_mode) else
                "not a regular file")
        raise RobotLoadError(f"URDF path {str(path)!r} is {kind}, not a regular file")
    if info.st_size > MAX_URDF_BYTES:
        raise RobotLoadError(f"URDF file {str(path)!r} has {info.st_size / 2 ** 20:.0f} MiB; "
                             f"at most {MAX_URDF_BYTES // 2 ** 20} MiB are read")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise RobotLoadError(f"URDF file {str(path)!r} cannot be read: "
                             f"{exc.strerror or exc}") from None
    if not data.strip():
        raise _fail(path, "the file is empty (a URDF starts with <robot>)")
    return data


def _one_line(message) -> str:
    """A C++ or parser error message as one line: the ``message:`` part of a Pinocchio/coal
    exception when there is one, all lines joined with ``; `` and at most 300 characters."""
    lines = [line.strip() for line in str(message).splitlines() if line.strip()]
    for k, line in enumerate(lines):
        if line.startswith("message:"):
            lines = [line[len("message:"):].strip()] + lines[k + 1:]
            break
    text = "; ".join(lines)
    return text if len(text) <= 300 else text[:297] + "…"


def build_geometry(model, urdf_path: Path, kind: str = "visual", package_dirs=()):
    """Pinocchio's geometry model (``visual`` or ``collision``) of a URDF, its meshes loaded.

    A mesh that cannot be loaded raises `RobotLoadError` in one line naming the file, instead
    of the multi-line C++ message of the mesh loader.
    """
    import pinocchio as pin

    kinds = {"visual": pin.GeometryType.VISUAL, "collision": pin.GeometryType.COLLISION}
    dirs = [str(d) for d in package_dirs] or [str(Path(urdf_path).parent)]
    with captured_stderr():
        try:
            return pin.buildGeomFromUrdf(model, str(urdf_path), kinds[kind], package_dirs=dirs)
        except (ValueError, RuntimeError) as exc:
            failure = _one_line(exc)
    raise _fail(Path(urdf_path), f"cannot load the {kind} geometry (package dirs {dirs}): "
                                 f"{failure}")


def _normalise(root) -> tuple[list[str], dict[str, str]]:
    """Rewrite continuous joints as unbounded revolute joints; an effort that is missing, not
    finite, ≤ 0 or unbounded is written as 0 and returned with what the file said."""
    from lxml import etree

    continuous, unusable = [], {}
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
        if effort is None:
            unusable[name] = "missing"
        else:
            value = float(effort)    # well-formed: checked by _check_elements
            if not math.isfinite(value):
                unusable[name] = f"{format_number(value)} N·m"
            elif value <= 0 or value >= UNBOUNDED_EFFORT:
                unusable[name] = f"{format_number(value)} N·m"
        if name in unusable:         # refused later unless limits are supplied
            limit.set("effort", "0")
        if limit.get("velocity") is None:
            limit.set("velocity", "0")
    return continuous, unusable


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
    return np.flatnonzero(~np.isfinite(values) | (values <= 0) | (values >= UNBOUNDED_EFFORT))


PLACEHOLDER_RADIUS = 0.03
"""Radius, m, of the sphere drawn in place of a mesh that was not found."""


def geometry_xml(urdf_path: Path, package_dirs: tuple[Path, ...] = ()) -> str:
    """The URDF's XML as the viewer loads it (``pin.buildGeomFromUrdfString``): normalised
    like the model's (continuous joints, missing efforts: urdfdom refuses those), every mesh
    that is found written as its absolute path, every mesh that is not found replaced by a
    sphere of radius `PLACEHOLDER_RADIUS` (logged as a warning)."""
    from lxml import etree

    urdf_path = Path(urdf_path)
    parser = etree.XMLParser(remove_comments=True, resolve_entities=False, no_network=True)
    root = etree.fromstring(_read_bytes(urdf_path), parser)
    search = package_search_dirs(urdf_path, tuple(package_dirs))
    declared = tuple(Path(d) for d in package_dirs) + tuple(ros_package_path())
    replaced = 0
    for mesh in list(root.iter("mesh")):
        file, _ = resolve_mesh(mesh.get("filename") or "", urdf_path, search, declared)
        if file is None:
            mesh.getparent().replace(mesh, etree.Element(
                "sphere", radius=f"{PLACEHOLDER_RADIUS:g}"))
            replaced += 1
        else:
            mesh.set("filename", str(Path(file).resolve()))
    if replaced:
        log.warning("%s: %d mesh(es) not found are drawn as spheres of radius %g m", urdf_path,
                    replaced, PLACEHOLDER_RADIUS)
    _normalise(root)
    return etree.tostring(root, encoding="unicode")
