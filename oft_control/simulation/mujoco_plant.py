"""`MujocoPlant`: MuJoCo as a second, independent plant engine for a `Robot`.

The Pinocchio plant (`oft_control.simulation`) integrates ``pin.aba`` with our own RK4. This
module compiles the same URDF into a MuJoCo model so that a closed loop can be checked on an
engine that shares no dynamics code with it (plant theory: docs/theory.md §7).

What is compiled (`mujoco_urdf_xml`):

* the robot's URDF (``robot.urdf_path``) without ``<visual>``, ``<collision>``,
  ``<transmission>`` and ``<gazebo>`` (MuJoCo cannot read the .dae meshes, and geometry plays
  no part in the dynamics: there are no contacts);
* every joint of ``robot.locked_joints`` made ``fixed``, its child's origin moved by the locked
  value along the axis (prismatic: translation, revolute/continuous: rotation), as
  ``pin.buildReducedModel`` does;
* a ``<mujoco><compiler .../></mujoco>`` extension: ``fusestatic="false"`` (bodies behind
  fixed joints stay separate welded bodies with their own URDF inertia, no re-summing),
  ``discardvisual="true"``, ``inertiafromgeom="false"`` (inertia from ``<inertial>`` only),
  ``balanceinertia="false"``, ``boundmass="0"``, ``boundinertia="0"`` (no inertia is altered),
  ``angle="radian"``. Every plant checks itself when built: mj_inverse must equal
  ``pin.rnea`` of the Robot's model at seeded random states (`PINOCCHIO_AGREEMENT`), which
  refuses a Robot whose inertias are not its URDF's (e.g. from `Robot.with_parameters`).

After compiling: joint-limit constraints off (``jnt_limited = 0``), actuator force limits off
(``jnt_actfrclimited = 0``; we saturate τ ourselves), the URDF's ``<dynamics>`` damping and
friction replaced by the arguments, gravity (0, 0, −9.81) m/s² as Pinocchio, integrator RK4 at
the timestep dt, MuJoCo's automatic reset of an unstable state off. The torque enters
through ``qfrc_applied`` (a generalized force straight on the joint's dof: no actuator model,
no gear, no force range), held over the step.

Joint order: MuJoCo numbers its joints by its own body tree; every array of this class
(q, v, τ, friction, armature) is in Pinocchio's q order (``robot.joint_names``), mapped by
joint name.

Friction (``dof_damping``, ``dof_frictionloss``): viscous f_v·q̇ is a passive force, exact.
Coulomb friction is MuJoCo's ``frictionloss``, a *soft constraint* solved at every RK4 stage,
not the force −f_c·sgn(q̇). For one joint of inertia I its force is f = −d·I·(a₀ + b·q̇)
clipped to |f| ≤ f_c (a₀: the acceleration without it; d = solimp[0] = 0.9,
b = 2/(solimp[1]·solref[0]) = 105 1/s by default), so

* at rest against |τ| < f_c the joint is not held: it creeps at q̇ = (1 − d)·τ/(d·b·I);
* in motion above q̇* = f_c/(d·b·I) the force is exactly −f_c·sgn(q̇);
* below q̇* an unforced joint decays as exp(−d·b·t) instead of stopping in finite time

(measured in tests/simulation/test_loop_mujoco.py::test_frictionloss_is_a_soft_coulomb_constraint).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import ConfigError, RobotLoadError, format_vector
from ..model.robot import Robot

log = logging.getLogger(__name__)

GRAVITY = (0.0, 0.0, -9.81)
"""Gravity of both engines, m/s² (Pinocchio's default)."""
FRICTION_MODELS = ("viscous+coulomb",)
"""Friction models the MuJoCo plant can represent: viscous f_v·q̇ (damping) plus Coulomb f_c
(frictionloss). Zero values switch either part off."""
PINOCCHIO_AGREEMENT = 1e-9
"""Largest |mj_inverse − rnea| / max(1 N·m, |τ|) accepted when a plant is built."""
STRIPPED_ELEMENTS = ("visual", "collision", "transmission", "gazebo")
"""URDF elements removed before MuJoCo compiles the file."""
COMPILER_OPTIONS = {"fusestatic": "false", "discardvisual": "true", "inertiafromgeom": "false",
                    "angle": "radian", "balanceinertia": "false", "boundmass": "0",
                    "boundinertia": "0"}
"""Attributes of the ``<mujoco><compiler/></mujoco>`` extension (see the module docstring)."""


def build_plant(plant, dt: float, *, viscous=None, coulomb=None, armature=None) -> MujocoPlant:
    """The MuJoCo engine's factory (`engines.ENGINES`): a `MujocoPlant` of a plant description
    (`simulation.plant.PinocchioPlant`: its robot, its viscous + Coulomb friction, the armature of
    its model), or with `viscous`, `coulomb`, `armature` in place of the plant's own."""
    if plant.friction is not None and viscous is None and coulomb is None:
        viscous, coulomb = _viscous_coulomb(plant.friction)
    return MujocoPlant(plant.robot, dt, viscous=viscous, coulomb=coulomb, armature=armature)


def _viscous_coulomb(friction):
    """(f_v, f_c) of a friction model MuJoCo can represent (viscous damping + frictionloss);
    the engine registry refuses the other terms before a run starts."""
    if "coulomb" in friction.terms:
        log.info("the MuJoCo plant's Coulomb friction is its frictionloss soft constraint: "
                 "the smoothing ε of %s is not used", friction.model)
    n = friction.num_joints
    zero = np.zeros(n)
    return (zero if friction.viscous is None else np.asarray(friction.viscous, float),
            zero if friction.coulomb is None else np.asarray(friction.coulomb, float))


@dataclass(frozen=True)
class MujocoFriction:
    """The plant's joint friction and rotor inertia, per joint in q order.

    Attributes:
        viscous: f_v, N·m·s/rad (≥ 0): τ_f = −f_v·q̇ (MuJoCo ``dof_damping``).
        coulomb: f_c, N·m (≥ 0): |τ_f| ≤ f_c (MuJoCo ``dof_frictionloss``, a soft constraint).
        armature: J_m, kg·m² (≥ 0): rotor inertia added to M(q)'s diagonal (``dof_armature``).
    """

    viscous: np.ndarray
    coulomb: np.ndarray
    armature: np.ndarray

    def to_dict(self) -> dict:
        """JSON-ready copy (units in the keys)."""
        return {"viscous_Nms_per_rad": self.viscous.tolist(), "coulomb_Nm": self.coulomb.tolist(),
                "armature_kgm2": self.armature.tolist()}


def joint_friction(robot: Robot, viscous=None, coulomb=None, armature=None,
                   friction_model: str = "viscous+coulomb") -> MujocoFriction:
    """Validated per-joint f_v, f_c, J_m (a scalar applies to every joint).

    Defaults: no friction, and the armature of the Pinocchio model (``robot.model.armature``),
    so that both engines describe the same arm.
    """
    if friction_model not in FRICTION_MODELS:
        raise ConfigError(f"friction model {friction_model!r} is not available on the MuJoCo "
                          f"plant (MuJoCo has viscous damping and Coulomb frictionloss only); "
                          f"valid: {list(FRICTION_MODELS)}")
    n = robot.nv
    values = {}
    for name, value, unit, default in (
            ("viscous", viscous, "N·m·s/rad", 0.0), ("coulomb", coulomb, "N·m", 0.0),
            ("armature", armature, "kg·m²", np.asarray(robot.model.armature, float))):
        arr = np.asarray(default if value is None else value, dtype=float).ravel()
        if arr.size == 1:
            arr = np.full(n, arr[0])
        if arr.shape != (n,):
            raise ConfigError(f"{name} {format_vector(arr, unit)} has {arr.size} values; "
                              f"{robot.name} has {n} joints {robot.joint_names}")
        if not np.all(np.isfinite(arr)) or np.any(arr < 0):
            raise ConfigError(f"{name} {format_vector(arr, unit)} must be finite and ≥ 0")
        values[name] = arr.copy()
    return MujocoFriction(**values)


# --- URDF → MuJoCo ----------------------------------------------------------------------------

def _floats(text: str | None, default: tuple[float, ...]) -> np.ndarray:
    return np.array([float(x) for x in text.split()]) if text else np.array(default, float)


def _lock_joint(joint, value: float) -> None:
    """Make a URDF <joint> fixed at `value` (rad or m), folding the motion into its origin."""
    kind = joint.get("type")
    origin = joint.find("origin")
    if origin is None:
        from lxml import etree
        origin = etree.SubElement(joint, "origin")
    xyz = _floats(origin.get("xyz"), (0.0, 0.0, 0.0))
    rpy = _floats(origin.get("rpy"), (0.0, 0.0, 0.0))
    axis_el = joint.find("axis")
    axis = _floats(None if axis_el is None else axis_el.get("xyz"), (1.0, 0.0, 0.0))
    axis = axis / np.linalg.norm(axis)
    rotation = pin.rpy.rpyToMatrix(*rpy)
    if kind == "prismatic":
        xyz = xyz + rotation @ (axis * value)
    elif kind in ("revolute", "continuous"):
        rpy = pin.rpy.matrixToRpy(rotation @ pin.AngleAxis(value, axis).matrix())
    origin.set("xyz", " ".join(repr(float(x)) for x in xyz))
    origin.set("rpy", " ".join(repr(float(x)) for x in rpy))
    joint.set("type", "fixed")
    for tag in ("axis", "limit", "mimic", "dynamics", "safety_controller", "calibration"):
        for el in joint.findall(tag):
            joint.remove(el)


def mujoco_urdf_xml(robot: Robot) -> str:
    """The URDF text MuJoCo compiles for `robot` (see the module docstring for the edits)."""
    from lxml import etree

    if robot.urdf_path is None:
        raise RobotLoadError(f"{robot.name}: the MuJoCo plant is compiled from a URDF file; "
                             f"this robot has none (urdf_path is None)")
    try:
        root = etree.parse(str(robot.urdf_path),
                           etree.XMLParser(remove_comments=True)).getroot()
    except (OSError, etree.XMLSyntaxError) as exc:
        raise RobotLoadError(f"{robot.urdf_path}: cannot read the URDF for MuJoCo: {exc}") \
            from None
    for tag in STRIPPED_ELEMENTS:
        for el in list(root.iter(tag)):
            el.getparent().remove(el)
    for el in list(root.iter("mujoco")):
        el.getparent().remove(el)
    joints = {j.get("name"): j for j in root.iter("joint") if j.getparent() is root}
    missing = [name for name in robot.locked_joints if name not in joints]
    if missing:
        raise RobotLoadError(f"{robot.urdf_path}: locked joints {missing} are not in the URDF "
                             f"(joints: {sorted(joints)})")
    for name, value in robot.locked_joints.items():
        _lock_joint(joints[name], float(value))
    extension = etree.SubElement(root, "mujoco")
    etree.SubElement(extension, "compiler", **COMPILER_OPTIONS)
    return etree.tostring(root, encoding="unicode")


def compile_model(robot: Robot):
    """A `mujoco.MjModel` of `robot` (no friction, limits off); `RobotLoadError` if MuJoCo fails."""
    import mujoco

    xml = mujoco_urdf_xml(robot)
    try:
        model = mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        detail = " ".join(str(exc).split()) or type(exc).__name__
        raise RobotLoadError(f"{robot.urdf_path}: MuJoCo could not compile the URDF: "
                             f"{detail}") from None
    model.jnt_limited[:] = 0
    model.jnt_actfrclimited[:] = 0
    model.dof_damping[:] = 0.0
    model.dof_frictionloss[:] = 0.0
    model.dof_armature[:] = 0.0
    model.opt.gravity[:] = GRAVITY
    return model


# --- the plant --------------------------------------------------------------------------------

class MujocoPlant:
    """A `Robot` simulated by MuJoCo: RK4 at a fixed timestep, torque held over each step.

    Args:
        robot: the arm (URDF, locked joints; its effort limits are *not* given to MuJoCo).
        dt: timestep, s (> 0): one `step` advances the state by dt with the torque held
            (the controller's sample period in a closed loop).
        viscous, coulomb, armature, friction_model: the plant's joint friction and rotor
            inertia (see `joint_friction`; default: no friction, the Pinocchio armature).

    All vectors are in Pinocchio's q order (``robot.joint_names``): q in rad (m for a
    prismatic joint), v in rad/s, τ in N·m.
    """

    def __init__(self, robot: Robot, dt: float, *, viscous=None, coulomb=None, armature=None,
                 friction_model: str = "viscous+coulomb") -> None:
        if isinstance(dt, bool) or not isinstance(dt, (int, float, np.floating, np.integer)) \
                or not math.isfinite(dt) or dt <= 0:
            raise ConfigError(f"MuJoCo timestep dt = {dt!r} must be a finite number > 0 (s)")
        import mujoco

        self.mujoco = mujoco
        self.robot = robot
        self.friction = joint_friction(robot, viscous, coulomb, armature, friction_model)
        self.model = compile_model(robot)
        model, mujoco = self.model, self.mujoco
        names = robot.joint_names
        mj_names = [model.joint(j).name for j in range(model.njnt)]
        if sorted(mj_names) != sorted(names):
            raise RobotLoadError(f"{robot.name}: MuJoCo's moving joints {mj_names} differ from "
                                 f"Pinocchio's {names}")
        ids = [mj_names.index(name) for name in names]
        hinge_slide = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        bad = [names[k] for k, j in enumerate(ids) if int(model.jnt_type[j]) not in hinge_slide]
        if bad:
            raise RobotLoadError(f"{robot.name}: joints {bad} are not 1-dof in MuJoCo")
        self.qpos_index = np.array([model.jnt_qposadr[j] for j in ids], dtype=np.intp)
        """MuJoCo qpos address of each Pinocchio joint (q order)."""
        self.dof_index = np.array([model.jnt_dofadr[j] for j in ids], dtype=np.intp)
        """MuJoCo dof address of each Pinocchio joint (q order)."""
        self._check_against_pinocchio()
        model.dof_damping[self.dof_index] = self.friction.viscous
        model.dof_frictionloss[self.dof_index] = self.friction.coulomb
        model.dof_armature[self.dof_index] = self.friction.armature
        model.opt.timestep = float(dt)
        model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
        # a bad state must propagate (and stop a closed loop as diverged), not be reset to qpos0
        model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
        self.data = mujoco.MjData(model)
        self._qfrc_applied = self.data.qfrc_applied        # views into data, cached for `step`
        self._warnings = self.data.warning
        self._mj_step = mujoco.mj_step
        self._bad_qacc = int(mujoco.mjtWarning.mjWARN_BADQACC)
        self._unstable = False
        self.reset(np.zeros(robot.nv), np.zeros(robot.nv))

    @property
    def dt(self) -> float:
        """Timestep, s."""
        return float(self.model.opt.timestep)

    @property
    def num_joints(self) -> int:
        """n."""
        return len(self.dof_index)

    def reset(self, q: np.ndarray, v: np.ndarray) -> None:
        """Set the state (q in rad, v in rad/s, q order), time 0, no applied torque."""
        q, v = self._vector(q, "q", "rad"), self._vector(v, "v", "rad/s")
        mujoco, data = self.mujoco, self.data
        mujoco.mj_resetData(self.model, data)
        data.qpos[self.qpos_index] = q
        data.qvel[self.dof_index] = v
        self._unstable = False
        mujoco.mj_forward(self.model, data)

    def step(self, tau: np.ndarray) -> None:
        """Advance one timestep dt with the generalized torque τ (N·m, q order) held.

        τ goes to ``qfrc_applied`` unchanged (saturation is the caller's). MuJoCo's automatic
        reset of an unstable state is disabled; if it reports a non-finite or huge
        acceleration (``mjWARN_BADQACC``; MuJoCo also appends the warning to MUJOCO_LOG.TXT in
        the working folder), `q` and `v` read NaN until the next `reset`.
        """
        self._qfrc_applied[self.dof_index] = tau
        warning = self._warnings[self._bad_qacc]
        before = warning.number
        self._mj_step(self.model, self.data)
        if warning.number != before:
            self._unstable = True

    @property
    def q(self) -> np.ndarray:
        """Joint positions, rad (a copy, q order; NaN after an instability)."""
        if self._unstable:
            return np.full(self.num_joints, np.nan)
        return self.data.qpos[self.qpos_index]

    @property
    def v(self) -> np.ndarray:
        """Joint velocities, rad/s (a copy, q order; NaN after an instability)."""
        if self._unstable:
            return np.full(self.num_joints, np.nan)
        return self.data.qvel[self.dof_index]

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """(q, v) at once (copies, q order; NaN after an instability), rad and rad/s."""
        if self._unstable:
            return np.full(self.num_joints, np.nan), np.full(self.num_joints, np.nan)
        data = self.data
        return data.qpos[self.qpos_index], data.qvel[self.dof_index]

    @property
    def time(self) -> float:
        """Simulated time since the last `reset`, s."""
        return float(self.data.time)

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """τ (N·m) that gives acceleration a at (q, v) by ``mj_inverse`` (for tests).

        Includes the armature, the viscous friction (+f_v·v) and the frictionloss force of
        MuJoCo's soft constraint model (+f_c·sgn(v) in fast motion). Uses a scratch MjData:
        the simulated state is untouched.
        """
        mujoco = self.mujoco
        data = mujoco.MjData(self.model)
        data.qpos[self.qpos_index] = self._vector(q, "q", "rad")
        data.qvel[self.dof_index] = self._vector(v, "v", "rad/s")
        data.qacc[self.dof_index] = self._vector(a, "a", "rad/s²")
        mujoco.mj_inverse(self.model, data)
        return data.qfrc_inverse[self.dof_index].copy()

    def _check_against_pinocchio(self, states: int = 2) -> None:
        """`RobotLoadError` unless mj_inverse = rnea (frictionless, Pinocchio's armature) at a few
        seeded random states: the Robot's dynamics may differ from its URDF's (e.g. a model
        from `Robot.with_parameters`), and MuJoCo only sees the URDF."""
        robot, model = self.robot, self.model
        model.dof_armature[self.dof_index] = np.asarray(robot.model.armature, float)
        rng = np.random.default_rng(0)
        n = robot.nv
        worst, scale = 0.0, 1.0
        for _ in range(states):
            q, v, a = (rng.uniform(-1.0, 1.0, n) for _ in range(3))
            tau = robot.inverse_dynamics(q, v, a)
            worst = max(worst, float(np.abs(self.inverse_dynamics(q, v, a) - tau).max()))
            scale = max(scale, float(np.abs(tau).max()))
        model.dof_armature[:] = 0.0
        if not worst <= PINOCCHIO_AGREEMENT * scale:
            raise RobotLoadError(
                f"{robot.name}: MuJoCo's model of {robot.urdf_path} does not reproduce the "
                f"Pinocchio model's inverse dynamics (|Δτ| = {worst:.3g} N·m at a random state, "
                f"allowed {PINOCCHIO_AGREEMENT:g}·{scale:.3g}); the robot's inertial parameters "
                f"differ from its URDF's (e.g. Robot.with_parameters), and MuJoCo is compiled "
                f"from the URDF only")

    def config(self) -> dict:
        """JSON-ready description of the plant (stored as a result's ``config["plant"]``)."""
        return {"engine": "mujoco", "mujoco_version": self.mujoco.__version__,
                "integrator": "RK4", "timestep_s": self.dt, "torque_input": "qfrc_applied",
                "gravity_mps2": list(GRAVITY), "friction_model": FRICTION_MODELS[0],
                **self.friction.to_dict()}

    def _vector(self, value, name: str, unit: str) -> np.ndarray:
        arr = np.asarray(value, dtype=float).ravel()
        if arr.shape != (self.num_joints,):
            raise ConfigError(f"{name} {format_vector(arr, unit)} has {arr.size} values; "
                              f"{self.robot.name} has {self.num_joints} joints")
        return arr
