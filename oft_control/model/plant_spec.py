"""`PlantSpec`: what the arm really is, as plain values (``[plant]`` in a TOML file, the plant
options of ``oft run``) — held apart from the robot model the controller is built from
(docs/theory.md §7).

The plant starts as the controller's robot and then differs by: another URDF (same joint
names, e.g. an identified model against the catalogue URDF), joint friction, rotor inertia
(armature), a first-order actuator lag, and the engine that integrates it (our RK4 on
Pinocchio's ABA, or MuJoCo).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..errors import ConfigError
from .engines import DEFAULT_ENGINE, engine_named


@dataclass(frozen=True)
class PlantSpec:
    """The plant of a run.

    Attributes:
        engine: a name of the engine registry `engines.ENGINES` (``pinocchio``: ABA
            integrated by the simulator's RK4; ``mujoco``).
        friction: a friction preset name (``cicese_two_link``, ``panda_sigmoid``), ``urdf``
            (the URDF's ``<dynamics damping friction>``), or None; `friction_terms` and the
            coefficient fields below build one instead.
        friction_terms: terms joined by ``+`` (``viscous``, ``coulomb``, ``stribeck``,
            ``sigmoid``) with the coefficients in `friction_coefficients` (name → values).
        friction_coefficients: {coefficient: one value or one per joint}, e.g.
            ``{"viscous": [2.288, 0.175], "coulomb": [7.17, 1.734], "smoothing": 0.01}``.
        armature: rotor inertia J_m per joint, kg·m² (None: the URDF model's).
        actuator_time_constant: T_a per joint, s (None: no lag).
        urdf: a plant URDF other than the controller's model (None: the same robot).
    """

    engine: str = DEFAULT_ENGINE
    friction: str | None = None
    friction_terms: str | None = None
    friction_coefficients: dict = field(default_factory=dict)
    armature: tuple[float, ...] | None = None
    actuator_time_constant: tuple[float, ...] | None = None
    urdf: str | None = None

    def __post_init__(self) -> None:
        engine_named(self.engine)
        if self.friction is not None and self.friction_terms is not None:
            raise ConfigError(f"plant friction: give a preset ({self.friction!r}) or terms with "
                              f"coefficients ({self.friction_terms!r}), not both")
        if self.friction_coefficients and self.friction_terms is None:
            raise ConfigError(f"plant friction coefficients {sorted(self.friction_coefficients)} "
                              f"need friction_terms (e.g. 'viscous+coulomb')")
        for name in ("armature", "actuator_time_constant"):
            values = getattr(self, name)
            if values is None:
                continue
            values = tuple(float(v) for v in values)
            lower_ok = (lambda v: v >= 0) if name == "armature" else (lambda v: v > 0)
            if not values or not all(math.isfinite(v) and lower_ok(v) for v in values):
                raise ConfigError(f"plant {name} = {list(values)} must be finite and "
                                  f"{'≥ 0' if name == 'armature' else '> 0'} "
                                  f"({'kg·m²' if name == 'armature' else 's'} per joint)")
            object.__setattr__(self, name, values)

    @property
    def is_model(self) -> bool:
        """True when the plant is exactly the controller's robot on the default engine."""
        return self == PlantSpec()

    def to_dict(self) -> dict:
        """JSON-ready copy."""
        return {"engine": self.engine, "friction": self.friction,
                "friction_terms": self.friction_terms,
                "friction_coefficients": dict(self.friction_coefficients),
                "armature": None if self.armature is None else list(self.armature),
                "actuator_time_constant": (None if self.actuator_time_constant is None
                                           else list(self.actuator_time_constant)),
                "urdf": self.urdf}

    def summary(self) -> str:
        """One line for people: engine and what differs from the model."""
        parts = [self.engine]
        if self.urdf:
            parts.append(f"URDF {self.urdf}")
        if self.friction:
            parts.append(f"friction {self.friction}")
        if self.friction_terms:
            coeffs = ", ".join(f"{k} {v}" for k, v in self.friction_coefficients.items())
            parts.append(f"friction {self.friction_terms} ({coeffs})")
        if self.armature is not None:
            parts.append(f"armature {list(self.armature)} kg·m²")
        if self.actuator_time_constant is not None:
            parts.append(f"actuator lag {list(self.actuator_time_constant)} s")
        return ", ".join(parts) if len(parts) > 1 else f"{self.engine}, the model itself"


def broadcast_one(value, n: int):
    """A per-joint coefficient as given (``[plant]``, ``--viscous``…): one value — a number or
    a one-element list — serves all `n` joints; anything else is returned as it is (its
    length is checked by `JointFriction`)."""
    if isinstance(value, (int, float)):
        return (float(value),) * n
    if isinstance(value, (list, tuple)) and len(value) == 1 and isinstance(value[0], (int, float)):
        return (float(value[0]),) * n
    return value


def plant_friction(spec: PlantSpec, robot):
    """The `JointFriction` of a plant spec for `robot` (its joint count and URDF), or None."""
    from .friction import JointFriction, friction_preset, from_urdf_dynamics
    from .friction_terms import COEFFICIENTS

    n = robot.nv
    if spec.friction == "urdf":
        if robot.urdf_path is None:
            raise ConfigError("plant friction 'urdf' needs a robot loaded from a URDF file")
        friction = from_urdf_dynamics(robot.urdf_path, robot.joint_names)
    elif spec.friction is not None:
        friction = friction_preset(spec.friction)
    elif spec.friction_terms is not None:
        unknown = sorted(set(spec.friction_coefficients) - set(COEFFICIENTS))
        if unknown:
            raise ConfigError(f"plant friction coefficient {unknown[0]!r} is unknown; valid: "
                              f"{list(COEFFICIENTS)}", value=unknown[0], valid=list(COEFFICIENTS))
        coeffs = {k: (v if COEFFICIENTS[k].shared else broadcast_one(v, n))
                  for k, v in spec.friction_coefficients.items()}
        friction = JointFriction(spec.friction_terms, **coeffs)
    else:
        return None
    if friction.num_joints != n:
        raise ConfigError(f"plant friction has {friction.num_joints} joints; {robot.name} has "
                          f"{n} {robot.joint_names}")
    return friction
