"""Reading a URDF file before Pinocchio sees it: XML and structure validation (yourdfpy),
``package://`` mesh resolution, and the normalisation Pinocchio needs.

Every problem becomes one `RobotLoadError` line naming the file and the problem, instead of
urdfdom's C++ stderr noise followed by a bare ``ValueError``.
"""

from __future__ import annotations

import contextlib
import logging
import io
import math
import os
import stat
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import RobotLoadError, format_number

log = logging.getLogger(__name__)

MOVING_TYPES = ("revolute", "continuous", "prismatic")
"""URDF joint types of a fixed-base arm (one degree of freedom each)."""
REFUSED_TYPES = ("floating", "planar")
"""URDF joint types that make a floating or multi-dof base: refused."""
UNBOUNDED = 1e300
"""Position limit written for continuous joints (Pinocchio reads it as unbounded)."""
UNBOUNDED_EFFORT = 1e30
"""An effort limit ≥ this (N·m) counts as unbounded, i.e. not a usable torque limit."""
MAX_URDF_BYTES = 100 * 2 ** 20
"""Largest URDF file read (100 MiB); meshes are separate files and not counted."""
INERTIA_ATTRIBUTES = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
"""The six attributes a URDF ``<inertia>`` must have (kg·m², about the centre of mass)."""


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


def _fail(path: Path, problem: str) -> RobotLoadError:
    return RobotLoadError(f"{path}: {problem}")


def ros_package_path() -> list[Path]:
    """The folders of the ``ROS_PACKAGE_PATH`` environment variable."""
    return [Path(e) for e in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if e]


def package_search_dirs(urdf_path: Path, extra: tuple[Path, ...] = ()) -> list[Path]:
    """Folders searched for ``package://P/...``: `extra`, the URDF's ancestors, ROS_PACKAGE_PATH."""
    dirs = [Path(d) for d in extra]
    dirs += list(Path(urdf_path).resolve().parents)
    dirs += ros_package_path()
    return dirs


def _package_xml_names(file: Path, package: str) -> bool:
    """Whether a folder above `file` (resolved) is a ROS package named `package`: it holds a
    ``package.xml`` whose ``<name>`` is `package` (a colcon ``--symlink-install`` links the
    installed files to that source package)."""
    from lxml import etree

    for folder in file.parents:
        manifest = folder / "package.xml"
        if manifest.is_file():
            try:
                parser = etree.XMLParser(resolve_entities=False, no_network=True)
                name = etree.parse(str(manifest), parser).getroot().findtext("name")
            except (OSError, etree.XMLSyntaxError):
                return False
            return (name or "").strip() == package
    return False


def _inside(file: Path, folder: Path) -> bool:
    """Whether `file`, symbolic links and ``..`` resolved, lies inside `folder` (resolved)."""
    try:
        file.resolve().relative_to(folder.resolve())
    except (ValueError, OSError, RuntimeError):
        return False
    return True


def resolve_mesh(uri: str, urdf_path: Path, search: list[Path],
                 declared: tuple[Path, ...] = ()) -> tuple[Path | None, Path | None]:
    """(file, package dir) for a mesh URI; file is None when it cannot be found.

    ``package://P/rest`` is looked up as ``D/P/rest`` for every search folder D (and as
    ``D/rest`` when D itself is named P); ``file://`` and plain paths are taken relative to
    the URDF's folder. A package URI whose path leaves its package folder ``D/P``
    (``package://P/../../etc/passwd``, P = ``..``) raises `RobotLoadError`, and so does one
    that is a symbolic link to a file outside ``D/P`` unless that file lies inside a
    `declared` folder (``--package-dir``, ROS_PACKAGE_PATH) or inside a ROS package named P
    (a ``package.xml`` naming it: what ``colcon build --symlink-install`` links to).
    """
    if uri.startswith("package://"):
        package, _, rest = uri[len("package://"):].partition("/")
        if package in ("", ".", "..") or "\\" in package or not rest:
            raise _fail(urdf_path, f"mesh URI {uri!r} has no valid package name and file "
                                   f"(expected package://PACKAGE/path/to/mesh)")
        for d in search:
            for folder, file, pkg_dir in ((d / package, d / package / rest, d),
                                          (d, d / rest, d.parent)):
                if folder is d and d.name != package:
                    continue
                if not file.is_file():
                    continue
                lexical = Path(os.path.normpath(file)).is_relative_to(os.path.normpath(folder))
                if not lexical or not (_inside(file, folder) or any(
                        _inside(file, d) for d in declared)
                        or _package_xml_names(file.resolve(), package)):
                    raise _fail(urdf_path, f"mesh URI {uri!r} points outside its package "
                                           f"folder {str(folder)!r} (to {str(file.resolve())!r});"
                                           f" a package:// file must lie inside the package "
                                           f"(a symbolic link may point into a --package-dir "
                                           f"folder or a package whose package.xml names "
                                           f"{package!r})")
                return file, pkg_dir
        return None, None
    name = uri[len("file://"):] if uri.startswith("file://") else uri
    candidate = Path(name) if Path(name).is_absolute() else Path(urdf_path).parent / name
    return (candidate, None) if candidate.is_file() else (None, None)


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
    urdf.validate(validation_fn=lambda errs: errors.extend(errs) or not errs)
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


_NUMBERS = {"origin": {"xyz": 3, "rpy": 3}, "axis": {"xyz": 3}, "mass": {"value": 1},
            "inertia": {k: 1 for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")},
            "limit": {"lower": 1, "upper": 1, "effort": 1, "velocity": 1}}


def _check_elements(path: Path, root) -> None:
    """Required names and elements, unique names, and well-formed numbers, naming the element."""
    if not root.get("name"):
        raise _fail(path, "the <robot> element has no name attribute")
    seen: dict[str, set] = {"link": set(), "joint": set()}
    joint_names = [j.get("name") for j in root.findall("joint")]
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
                _check_mimic(path, element, owner, joint_names)
            else:
                _check_inertial(path, element, owner)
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
                        shown = text if len(text) <= 40 or count > 1 else format_number(text)
                        shown = _clip(shown)
                        if len(values) != count:
                            raise _fail(path, f"{owner}: <{tag} {attribute}=\"{shown}\"> needs "
                                              f"{count} number{'s' if count > 1 else ''} "
                                              f"(line {sub.sourceline})")
                        if (tag, attribute) != ("limit", "effort") and not all(
                                math.isfinite(v) for v in values):
                            hint = (" (a joint without position limits is type=\"continuous\")"
                                    if attribute in ("lower", "upper") else "")
                            raise _fail(path, f"{owner}: <{tag} {attribute}=\"{shown}\"> must be "
                                              f"finite{hint} (line {sub.sourceline})")
                        if (tag, attribute) == ("limit", "velocity") and values[0] < 0:
                            raise _fail(path, f"{owner}: <limit velocity=\"{shown}\"> must be ≥ 0 "
                                              f"(rad/s or m/s) (line {sub.sourceline})")


def _clip(text: str, chars: int = 40) -> str:
    """Attribute text shortened to `chars` characters for a message."""
    return text if len(text) <= chars else text[:chars - 1] + "…"


def _check_mimic(path: Path, joint, owner: str, joint_names: list) -> None:
    """Refuse a ``<mimic>`` of a joint that does not exist (`mimic_joints` lists the others:
    the loader refuses them unless they are locked)."""
    mimic = joint.find("mimic")
    if mimic is None:
        return
    target = mimic.get("joint")
    if not target or target not in joint_names:
        others = [n for n in joint_names if n != joint.get("name")]
        shown = ", ".join(repr(n) for n in others[:8]) + (", …" if len(others) > 8 else "")
        raise _fail(path, f"{owner}: <mimic joint=\"{_clip(str(target or ''))}\"> names no "
                          f"joint of this URDF (joints: [{shown}]); mimic joints are not "
                          f"supported anyway: remove the <mimic> (line {mimic.sourceline})")


def mimic_joints(root) -> dict[str, str]:
    """Joints with a ``<mimic>``, each with ``mimics 'shoulder' (multiplier -0.5, offset 0)``."""
    out = {}
    for joint in root.findall("joint"):
        mimic = joint.find("mimic")
        if mimic is not None and joint.get("type") in MOVING_TYPES:
            out[joint.get("name")] = (f"mimics {mimic.get('joint')!r} (multiplier "
                                      f"{format_number(mimic.get('multiplier', '1'))}, offset "
                                      f"{format_number(mimic.get('offset', '0'))})")
    return out


def _check_inertial(path: Path, link, owner: str) -> None:
    """An ``<inertial>`` needs ``<mass value>`` and an ``<inertia>`` with all six attributes."""
    inertial = link.find("inertial")
    if inertial is None:
        return
    mass = inertial.find("mass")
    if mass is None or mass.get("value") is None:
        raise _fail(path, f"{owner}: <inertial> has no <mass value=\"…\"/> (kg) "
                          f"(line {inertial.sourceline})")
    inertia = inertial.find("inertia")
    if inertia is None:
        raise _fail(path, f"{owner}: <inertial> has no <inertia> element (needs "
                          f"{', '.join(INERTIA_ATTRIBUTES)}, kg·m²) (line {inertial.sourceline})")
    absent = [a for a in INERTIA_ATTRIBUTES if inertia.get(a) is None]
    if absent:
        raise _fail(path, f"{owner}: <inertia> has no {', '.join(absent)} attribute"
                          f"{'s' if len(absent) > 1 else ''} (needs all of "
                          f"{', '.join(INERTIA_ATTRIBUTES)}, kg·m²) (line {inertia.sourceline})")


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
