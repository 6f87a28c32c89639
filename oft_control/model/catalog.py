"""Where robots come from: the bundled URDFs, example-robot-data's arms, any URDF file;
`load_robot` and `load_urdf` (validation, locked joints, effort limits, load-time checks).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import ConfigError, RobotLoadError, format_number
from .inertia import inertial_problems
from .robot import Robot, neutral_posture, validated_torque_limit

log = logging.getLogger(__name__)

URDF_DIR = Path(__file__).resolve().parents[1] / "urdf"   # a link to the top-level urdf/
"""Folder of the URDF files bundled with oft_control (``two_link`` …)."""


_UR_HOME = (0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0)
ERD_HOMES: dict[str, tuple[float, ...]] = {
    name: _UR_HOME for name in ("ur3", "ur3_limited", "ur5", "ur5_limited", "ur10", "ur10_limited")}
"""Home postures (rad) for example-robot-data arms without an SRDF reference posture:
the UR elbow-up pose (upper arm vertical, forearm horizontal, tool pointing down)."""
ERD_LOCKED_JOINTS: dict[str, tuple[str, ...]] = {
    "panda": ("panda_finger_joint1", "panda_finger_joint2"),
    "panda_collision": ("panda_finger_joint1", "panda_finger_joint2"),
    # grippers with mimic joints (not supported unlocked): the driving and the mimic joints
    "baxter": tuple(f"{s}_gripper_{f}_finger_joint" for s in "lr" for f in "lr"),
    "tiago_pro": tuple(f"gripper_{s}_{j}" for s in ("left", "right") for j in (
        "finger_joint", "inner_finger_left_joint", "fingertip_left_joint",
        "inner_finger_right_joint", "outer_finger_right_joint", "fingertip_right_joint")),
}
"""Joints locked by default (an arm tracks with its arm joints; the gripper is a payload)."""
ERD_LOADER_FIXES: dict[str, str] = {"ur3": "UR3Loader"}
"""example-robot-data 5.0 maps ``ur3`` to its UR5 loader; we load the UR3's own file instead."""


@dataclass(frozen=True)
class RobotEntry:
    """One loadable robot: its name, where it comes from, and notes for ``oft robots``."""

    name: str
    source: str
    detail: str


@dataclass(frozen=True)
class _ErdSource:
    urdf: Path
    package_dir: Path
    srdf: Path | None
    ref_posture: str | None
    rotor_parameters: bool


def bundled_robot_names() -> list[str]:
    """Names of the URDF files shipped in ``urdf/`` (without the extension)."""
    return sorted(p.stem for p in URDF_DIR.glob("*.urdf"))


def _erd_loaders() -> dict:
    from example_robot_data import robots_loader

    loaders = dict(robots_loader.ROBOTS)
    for name, cls in ERD_LOADER_FIXES.items():
        if hasattr(robots_loader, cls):
            loaders[name] = getattr(robots_loader, cls)
    return loaders


def erd_robot_names(fixed_base_only: bool = True) -> list[str]:
    """example-robot-data names loadable from a URDF (fixed-base ones only by default)."""
    return sorted(name for name, cls in _erd_loaders().items()
                  if cls.urdf_filename and not (fixed_base_only and cls.free_flyer))


def _erd_source(name: str) -> _ErdSource:
    from example_robot_data.robots_loader import getModelPath

    cls = _erd_loaders()[name]
    if cls.free_flyer:
        raise RobotLoadError(f"{name!r} is a floating-base robot in example-robot-data; "
                             f"oft_control is for fixed-base arms (e.g. {erd_robot_names()[:6]}…)")
    if not cls.urdf_filename:
        raise RobotLoadError(f"{name!r} comes as an SDF file in example-robot-data; only URDF "
                             f"models are supported")
    rel = Path(cls.path) / cls.urdf_subpath / cls.urdf_filename
    try:
        model_path = Path(getModelPath(str(rel)))
    except OSError as exc:
        raise RobotLoadError(f"example-robot-data has no file for {name!r}: {exc}") from None
    srdf = (model_path / cls.path / cls.srdf_subpath / cls.srdf_filename
            if cls.srdf_filename else None)
    return _ErdSource(model_path / rel, (model_path / ".." / "..").resolve(), srdf,
                      cls.ref_posture, bool(cls.has_rotor_parameters))


def available_robots() -> list[RobotEntry]:
    """Everything `load_robot` accepts by name (a URDF path is accepted as well)."""
    entries = [RobotEntry(n, "bundled", str(URDF_DIR / f"{n}.urdf")) for n in bundled_robot_names()]
    loaders = _erd_loaders()
    for name in erd_robot_names():
        cls = loaders[name]
        notes = [f"{cls.path}/{cls.urdf_subpath}/{cls.urdf_filename}"]
        if name in ERD_LOADER_FIXES:
            notes.append("own file (example-robot-data's 'ur3' returns the UR5)")
        if name in ERD_LOCKED_JOINTS:
            notes.append(f"locked: {', '.join(ERD_LOCKED_JOINTS[name])}")
        entries.append(RobotEntry(name, "example-robot-data", "; ".join(notes)))
    return entries


# --- loading -----------------------------------------------------------------------------------

def load_urdf(path: Path, name: str | None = None, package_dirs: tuple[Path, ...] = (), *,
              effort_limit=None, lock_joints=(), home=None,
              check: bool = True, source: str = "urdf", srdf: Path | None = None,
              reference_posture: str | None = None, rotor_parameters: bool = False) -> Robot:
    """Load a fixed-base arm from a URDF file (validated first; see `model.urdf.read_urdf`).

    Args:
        path: the URDF file; ``package://`` meshes are searched in `package_dirs`, the file's
            ancestor folders and ROS_PACKAGE_PATH.
        name: the robot's name (default: the file stem).
        effort_limit (Sequence[float] | Mapping[str, float] | None): τ_max per joint, N·m; required when the URDF's limits are 0, missing
            or unbounded: n values, or ``{joint: τ_max}`` for some joints (the others keep
            the URDF's limits, which must then be usable).
        lock_joints (Sequence[str] | Mapping[str, float | None]): joints to lock: names (locked at the reference posture, else 0 moved
            inside the limits), or ``{joint: value}`` (rad or m; None: as for a name).
        home (array_like | None): home posture q (rad) of the arm after locking.
        check: run the load-time integrity checks (positive masses, physical inertias).
        srdf: SRDF file (example-robot-data models).
        reference_posture: the SRDF posture that is the reference (home) posture.
        rotor_parameters: whether to read rotor inertias (armature) from the SRDF.
    """
    from .urdf import _one_line, captured_stderr, check_finite_limits, first_error_line, read_urdf

    info = read_urdf(Path(path), tuple(Path(d) for d in package_dirs), use_cache=True)
    name = name or info.path.stem
    failure: ValueError | RuntimeError | None
    with captured_stderr() as err:
        try:
            model = pin.buildModelFromXML(info.xml)
        except (ValueError, RuntimeError) as exc:
            failure = exc
        else:
            failure = None
    if failure is not None:
        detail = first_error_line(err[0] if err else "") or _one_line(failure)
        raise RobotLoadError(f"{info.path}: Pinocchio could not build a model: {detail}")
    model.name = name
    if info.continuous_joints:
        log.info("%s: continuous joints %s are modelled as unbounded revolute joints",
                 name, info.continuous_joints)

    reference = None
    if srdf is not None and Path(srdf).is_file():
        with captured_stderr():
            if rotor_parameters:
                pin.loadRotorParameters(model, str(srdf), False)
                model.armature = np.multiply(np.asarray(model.rotorInertia).ravel(),
                                             np.square(np.asarray(model.rotorGearRatio).ravel()))
            pin.loadReferenceConfigurations(model, str(srdf), False)
        if reference_posture and reference_posture in model.referenceConfigurations:
            reference = np.array(model.referenceConfigurations[reference_posture])

    locked: dict[str, float] = {}
    lock_values = (dict(lock_joints) if isinstance(lock_joints, dict)
                   else dict.fromkeys(lock_joints or ()))
    lock_joints = tuple(lock_values)
    if lock_joints:
        names = list(model.names)
        unknown = [j for j in lock_joints if j not in names]
        if unknown:
            raise RobotLoadError(f"{name}: cannot lock {unknown} (--lock-joint): no such "
                                 f"joint; joints are {names[1:]}", value=unknown,
                                 valid=names[1:])
        q_lock = np.array(reference if reference is not None else neutral_posture(model, 0.0))
        ids = [model.getJointId(j) for j in lock_joints]
        for j, jid in zip(lock_joints, ids):
            if model.joints[jid].nq != 1:
                raise RobotLoadError(f"{name}: joint {j!r} has {model.joints[jid].nq} "
                                     f"coordinates; only 1-dof joints can be locked")
            k = model.joints[jid].idx_q
            if lock_values[j] is not None:
                q_lock[k] = _lock_value(name, j, lock_values[j], model.lowerPositionLimit[k],
                                        model.upperPositionLimit[k])
            locked[j] = float(q_lock[k])
        full = model
        model = pin.buildReducedModel(full, ids, q_lock)
        model.name = name
        if reference is not None:
            reference = np.concatenate([
                reference[full.joints[full.getJointId(model.names[k])].idx_q:][:model.joints[k].nq]
                for k in range(1, model.njoints)])

    if home is None and reference is not None:
        home = reference
    if model.nv == 0:
        raise RobotLoadError(f"{name}: the model has no moving joint (a fixed-base arm needs at "
                             f"least one revolute or prismatic joint)")
    if model.nq != model.nv:
        raise RobotLoadError(f"{name}: nq = {model.nq} ≠ nv = {model.nv}; oft_control handles "
                             f"one-coordinate joints only")
    joint_names = list(model.names)[1:]
    mimics = [f"joint {j!r} {info.mimic_joints[j]}" for j in joint_names if j in info.mimic_joints]
    if mimics:
        more = f" (and {len(mimics) - 3} more)" if len(mimics) > 3 else ""
        raise RobotLoadError(
            f"{info.path}: mimic joints are not supported (the plant would need a constraint): "
            f"{'; '.join(mimics[:3])}{more}; make each fixed (or lock it), or remove the <mimic> "
            f"to make it an independent actuated joint")
    lo, hi = np.array(model.lowerPositionLimit), np.array(model.upperPositionLimit)
    stuck = [f"{joint_names[i]} ({format_number(lo[i])} … {format_number(hi[i])})"
             for i in np.flatnonzero(~(hi > lo))]
    if stuck:
        raise RobotLoadError(
            f"{name}: joints whose position range is empty (lower = upper): {', '.join(stuck)}; "
            f"such a joint cannot move: make it type=\"fixed\", lock it (lock_joints), or give "
            f"it a range (a joint without limits is type=\"continuous\")")
    if isinstance(effort_limit, dict):
        effort_limit = named_effort_limits(name, joint_names, model.effortLimit, effort_limit,
                                           info)
    if effort_limit is None:
        bad = check_finite_limits(model.effortLimit)
        if bad.size:
            raise RobotLoadError(
                f"{name}: joints without a usable effort limit: "
                f"{effort_limit_problems(joint_names, model.effortLimit, bad, info)}; an effort "
                f"limit must be finite and > 0 N·m: supply them by name (oft --torque-limit "
                f"{_name_value_hint(joint_names, bad)} or load_robot(..., effort_limit="
                f"{{name: value}})) or all {model.nv} (--torque-limit a,b,…)")
    else:
        effort_limit = validated_torque_limit(effort_limit, name, list(model.names)[1:])
    robot = Robot(model, name, info.path, info.package_dirs, effort_limit, home, locked, source)
    if check:
        problems = inertial_problems(robot, info.links)
        if problems:
            more = f" (and {len(problems) - 1} more; run `oft check`)" if len(problems) > 1 else ""
            raise RobotLoadError(f"{name}: {problems[0]}{more}")
    return robot


def _lock_value(robot: str, joint: str, value, lower: float, upper: float) -> float:
    """A lock value (rad or m) checked: finite and inside the joint's position limits."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{robot}: lock value {value!r} of joint {joint!r} is not a number "
                          f"(--lock-joint NAME=VALUE, rad or m)", value=value) from None
    if not np.isfinite(value) or not lower <= value <= upper:
        raise ConfigError(f"{robot}: lock value {format_number(value)} of joint {joint!r} "
                          f"(--lock-joint {joint}=VALUE) is outside its position limits "
                          f"[{format_number(lower)}, {format_number(upper)}]", value=value,
                          valid=[float(lower), float(upper)])
    return value


def _name_value_hint(joint_names: list[str], bad) -> str:
    """``elbow=VALUE,wrist=VALUE`` for the joints at indices `bad`."""
    return ",".join(f"{joint_names[i]}=VALUE" for i in bad)


def named_effort_limits(robot: str, joint_names: list[str], urdf_limits, named: dict,
                        info) -> np.ndarray:
    """τ_max per joint (N·m): the URDF's limits with the joints of `named` (``{joint: N·m}``)
    replaced; every joint left must have a usable limit. Raises `ConfigError` naming the
    unknown joints or those still without a limit."""
    from .urdf import check_finite_limits

    unknown = [j for j in named if j not in joint_names]
    if unknown:
        raise ConfigError(f"{robot}: torque limit (--torque-limit NAME=VALUE) for {unknown}: "
                          f"no such moving joint; joints are {joint_names}", value=unknown,
                          valid=joint_names)
    limits = np.array(urdf_limits, dtype=float)
    for joint, value in named.items():
        limits[joint_names.index(joint)] = float(value)
    given = np.array([j in named for j in joint_names])
    bad = [i for i in check_finite_limits(limits) if not given[i]]
    if bad:
        given_text = ",".join(f"{j}={format_number(v)}" for j, v in named.items())
        raise ConfigError(f"{robot}: joints still without a usable effort limit: "
                          f"{effort_limit_problems(joint_names, limits, bad, info)}; add them "
                          f"(--torque-limit {given_text},{_name_value_hint(joint_names, bad)})",
                          value=[joint_names[i] for i in bad])
    return validated_torque_limit(limits, robot, joint_names)


def _package_dir(folder) -> Path:
    """A ``package_dirs`` entry checked: an existing folder, else `ConfigError`."""
    path = Path(folder).expanduser()
    if not path.is_dir():
        raise ConfigError(f"package folder {str(path)!r} (--package-dir) "
                          f"{'is not a folder' if path.exists() else 'does not exist'}; give a "
                          f"folder that holds ROS packages (e.g. a workspace's install/share "
                          f"or src)", value=str(path))
    return path


def effort_limit_problems(joint_names: list[str], values, bad, info) -> str:
    """``elbow = 0 N·m, wrist (missing)``: the unusable effort limits `bad` (indices), as the
    URDF wrote them (`info.unusable_effort`) when known, else as Pinocchio read them."""
    parts = []
    for i in bad:
        joint = joint_names[i]
        what = info.unusable_effort.get(joint)
        if what == "missing":
            parts.append(f"{joint} (missing)")
        else:
            parts.append(f"{joint} = {what or format_number(values[i]) + ' N·m'}")
    return ", ".join(parts)


def load_robot(spec: str | Path, *, effort_limit=None, lock_joints=None,
               home=None, package_dirs: tuple[Path, ...] = (), check: bool = True) -> Robot:
    """Load a fixed-base arm by bundled name, example-robot-data name, or URDF path.

    Args:
        spec: ``two_link`` (bundled), ``ur5``, ``panda``, … (example-robot-data; see
            `available_robots`), or the path of a ``.urdf`` file.
        effort_limit (Sequence[float] | Mapping[str, float] | None): τ_max per joint, N·m (default: the URDF's effort limits): n values,
            or ``{joint: τ_max}`` for the joints that lack one (or to override them).
        lock_joints (Sequence[str] | Mapping[str, float | None] | None): joints to lock, names or ``{joint: value}`` (rad or m) (default: none,
            Panda's fingers for ``panda``; a mapping adds to those defaults, names replace
            them).
        home (array_like | None): home posture q, rad (default: SRDF reference, a catalog pose, or neutral).
        package_dirs: extra folders for ``package://`` meshes (searched first), e.g. a
            ROS workspace's ``install/share`` or ``src``.
        check: run the load-time integrity checks.
    """
    text = str(spec)
    common = dict(effort_limit=effort_limit, home=home, check=check)
    dirs = tuple(_package_dir(d) for d in package_dirs)
    if text in bundled_robot_names():
        return load_urdf(URDF_DIR / f"{text}.urdf", text, dirs, lock_joints=lock_joints or (),
                         source="bundled", **common)
    if text.endswith(".urdf") or Path(text).is_file():
        return load_urdf(Path(text), package_dirs=dirs, lock_joints=lock_joints or (),
                         **common)
    loaders = _erd_loaders()
    if text in loaders:
        src = _erd_source(text)
        if home is None and text in ERD_HOMES:
            common["home"] = ERD_HOMES[text]
        defaults = ERD_LOCKED_JOINTS.get(text, ())
        locks = (defaults if lock_joints is None else
                 {**dict.fromkeys(defaults), **lock_joints} if isinstance(lock_joints, dict)
                 else tuple(lock_joints))
        return load_urdf(src.urdf, text, dirs + (src.package_dir,), lock_joints=locks,
                         source="example-robot-data", srdf=src.srdf,
                         reference_posture=src.ref_posture, rotor_parameters=src.rotor_parameters,
                         **common)
    raise RobotLoadError(f"unknown robot {text!r}: valid are the bundled names "
                         f"{bundled_robot_names()}, example-robot-data arms such as "
                         f"{[n for n in ('ur5', 'panda', 'ur10', 'kinova') if n in loaders]} "
                         f"(`oft robots` lists all), or a path to a .urdf file")
