"""The plant: what the arm really is, held apart from the `Robot` a controller is built from
(docs/theory.md §7).

A `PinocchioPlant` is a robot model (its own inertias, armature and effort limits; possibly
another URDF than the controller's) plus joint friction and an optional first-order actuator
lag, integrated by the simulator's RK4:

    M(q) q̈ + C(q, q̇) q̇ + g(q) + J_m q̈ + τ_f(q̇) = τ_a,
    τ_a = sat(τ_cmd)                      (no lag), or  T_a τ̇_a = sat(τ_cmd) − τ_a  (lag).

The rotor inertia J_m is the model's ``armature`` (Pinocchio's ABA includes it). Friction is
any object with ``torque(v) -> τ_f`` (N·m, vectorised over leading axes), ``to_dict()`` and
``terms`` (`FrictionLaw`; e.g. `model.friction.JointFriction`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
import pinocchio as pin

from ..errors import ConfigError, format_vector
from ..model.engines import DEFAULT_ENGINE
from ..model.robot import Robot


class FrictionLaw(Protocol):
    """What a plant's friction offers: τ_f(q̇), its description and its terms."""

    @property
    def terms(self) -> tuple[str, ...]:
        """Names of its terms (`model.friction_terms.FRICTION_TERMS`), e.g. ``("viscous",)``."""

    def torque(self, v) -> np.ndarray:
        """τ_f, N·m, for joint velocities v (rad/s) of shape (…, n)."""

    def to_dict(self) -> dict:
        """A JSON-ready description (a result's ``config["plant"]["friction"]``)."""


@dataclass
class PinocchioPlant:
    """A robot as the plant: ABA of its own model, friction, actuator lag.

    Attributes:
        robot: the plant's model (true inertias, armature, effort limits τ_max in N·m).
        friction: joint friction with ``torque(v)`` (N·m), or None for none.
        actuator_time_constant: T_a per joint, s (None: the applied torque is sat(τ_cmd)).
    """

    robot: Robot
    friction: FrictionLaw | None = None
    actuator_time_constant: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = self.robot.nv
        if self.actuator_time_constant is not None:
            tau = np.asarray(self.actuator_time_constant, dtype=float).ravel()
            if tau.shape == (1,):
                tau = np.full(n, tau[0])
            if tau.shape != (n,) or not np.all(np.isfinite(tau)) or np.any(tau <= 0):
                raise ConfigError(f"actuator time constant {format_vector(tau, 's')} needs {n} "
                                  f"finite values > 0 (one per joint of {self.robot.name})")
            self.actuator_time_constant = tau

    @property
    def num_joints(self) -> int:
        """Number of joints n."""
        return self.robot.nv

    @property
    def has_lag(self) -> bool:
        """True when the applied torque lags the command (an extra state τ_a per joint)."""
        return self.actuator_time_constant is not None

    @property
    def torque_limit(self) -> np.ndarray:
        """τ_max per joint, N·m."""
        return self.robot.effort_limit

    def check_lag_step(self, dt: float) -> None:
        """Refuse an actuator lag shorter than the RK4 step `dt` (s): RK4 integrates
        T_a τ̇_a = sat(τ_cmd) − τ_a stably and without overshoot only for dt/T_a up to ≈ 2.8,
        and a lag shorter than a step is not resolved anyway. The rule: T_a ≥ dt on every
        joint, or no lag at all (the applied torque is then sat(τ_cmd))."""
        lag = self.actuator_time_constant
        if lag is None:                                     # not has_lag
            return
        short = np.flatnonzero(lag < dt * (1 - 1e-9))
        if short.size:
            names = self.robot.joint_names
            detail = ", ".join(f"{names[i]} {lag[i]:g} s" for i in short)
            raise ConfigError(f"actuator lag T_a shorter than the RK4 step dt = {dt:g} s "
                              f"({detail}): the lag cannot be integrated at that step; give "
                              f"T_a ≥ {dt:g} s, a smaller dt, or no lag (then the applied "
                              f"torque is sat(τ_cmd))",
                              value=lag[short].tolist(),
                              valid=f">= {dt:g}")

    def lag_rate(self, tau_saturated: np.ndarray, tau_applied: np.ndarray) -> np.ndarray:
        """τ̇_a = (sat(τ_cmd) − τ_a) / T_a, N·m/s."""
        return (tau_saturated - tau_applied) / self.actuator_time_constant

    def accelerations(self, size: int | None = None, threads: int = 1):
        """``a(q, v, τ_a)``: joint accelerations (rad/s²) by ABA with friction subtracted.

        `size` None: one member, (n,) arrays, ``pin.aba`` (WORLD convention); else (size, n)
        arrays through ``pin.abaInParallel`` with a ``ModelPool`` of `threads` threads (the
        same arithmetic, so a batch member equals its single run).
        """
        model, data, friction = self.robot.model, self.robot.data, self.friction
        if size is None:
            aba, world = pin.aba, pin.Convention.WORLD
            if friction is None:
                return lambda q, v, tau: aba(model, data, q, v, tau, world)
            return lambda q, v, tau: aba(model, data, q, v, tau - friction.torque(v), world)
        pool = pin.ModelPool(model, max(threads, 1))
        parallel, n = pin.abaInParallel, self.robot.nv

        def batch(q, v, tau):
            out = np.empty((size, n))
            if friction is not None:
                tau = tau - friction.torque(v)
            parallel(threads, pool, np.ascontiguousarray(q).T, np.ascontiguousarray(v).T,
                     np.ascontiguousarray(tau).T, out.T)
            return out
        return batch

    def describe(self) -> dict:
        """JSON-ready description stored in a result's ``config["plant"]``."""
        return {"engine": DEFAULT_ENGINE, "robot": self.robot.name,
                "urdf": str(self.robot.urdf_path) if self.robot.urdf_path else None,
                "armature": np.asarray(self.robot.model.armature, float).tolist(),
                "friction": None if self.friction is None else self.friction.to_dict(),
                "actuator_time_constant_s": (None if self.actuator_time_constant is None
                                             else self.actuator_time_constant.tolist())}


def as_plant(robot_or_plant) -> PinocchioPlant:
    """A `PinocchioPlant`: the argument itself, or a frictionless plant of a `Robot`."""
    if isinstance(robot_or_plant, PinocchioPlant):
        return robot_or_plant
    if isinstance(robot_or_plant, Robot):
        return PinocchioPlant(robot_or_plant)
    raise ConfigError(f"plant = {robot_or_plant!r} must be a Robot or a PinocchioPlant")


def build_plant(spec, robot: Robot) -> PinocchioPlant:
    """The Pinocchio plant a `PlantSpec` describes, starting from the controller's `robot`:
    another URDF (same joint names, the robot's torque limits), its armature, friction and
    actuator lag. (The MuJoCo engine is built by `mujoco_plant`.)"""
    from ..model.plant_spec import plant_friction

    body = robot
    if spec.urdf is not None:
        from ..model.catalog import load_robot
        from ..model.urdf import read_urdf

        # the model's locks, for the joints the plant file has (an identified URDF may have
        # welded the locked fingers already)
        joints = read_urdf(Path(spec.urdf), tuple(robot.package_dirs), warn=False,
                           use_cache=True).joint_types   # load_robot reads it cached too
        locks = {j: v for j, v in robot.locked_joints.items()
                 if joints.get(j, "fixed") != "fixed"}
        try:
            body = load_robot(spec.urdf, effort_limit=robot.effort_limit,
                              package_dirs=robot.package_dirs, lock_joints=locks or None)
        except ConfigError as exc:       # e.g. another arm's URDF: say which option it was
            raise ConfigError(f"plant URDF {spec.urdf!r} (--plant-urdf, [plant] urdf) does not "
                              f"fit the model {robot.name} {robot.joint_names}: {exc}") from None
        if body.joint_names != robot.joint_names:
            raise ConfigError(f"plant URDF {spec.urdf!r} has joints {body.joint_names}; the "
                              f"model {robot.name} has {robot.joint_names} (they must match, "
                              f"in order)")
    if spec.armature is not None:
        arm = np.asarray(spec.armature, float)
        if arm.shape == (1,):
            arm = np.full(body.nv, arm[0])
        if arm.shape != (body.nv,):
            raise ConfigError(f"plant armature {format_vector(arm, 'kg·m²')} needs {body.nv} "
                              f"values (one per joint of {body.name})")
        body = body.copy()
        body.model.armature[:] = arm
    return PinocchioPlant(body, friction=plant_friction(spec, body),
                          actuator_time_constant=spec.actuator_time_constant)
