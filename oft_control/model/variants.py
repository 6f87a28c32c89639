"""Plant variants of a robot for robustness studies: parameter errors and a payload
(the controller's model stays the robot as loaded, so the difference is unknown to it)."""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from .robot import Robot


def perturbed_plant(robot: Robot, payload_mass_kg: float, payload_com_m,
                    parameter_error_pct: float, rng: np.random.Generator) -> tuple[Robot, dict]:
    """The robot with parameter errors (drawn from `rng`) and the payload applied."""
    import pinocchio as pin

    pct = parameter_error_pct / 100.0
    model = robot.model
    blocks = []
    for j in range(1, model.njoints):
        inertia = model.inertias[j]
        mass, lever, rot = inertia.mass, np.array(inertia.lever), np.array(inertia.inertia)
        if pct > 0:
            mass *= 1 + rng.uniform(-pct, pct)
            lever = lever * (1 + rng.uniform(-pct, pct, 3))
            rot = _perturbed_inertia(rot, pct, rng, model.names[j])
        blocks.append(pin.Inertia(mass, lever, rot).toDynamicParameters())
    pi = np.concatenate(blocks)
    if payload_mass_kg > 0:
        payload = pin.Inertia(payload_mass_kg, np.array(payload_com_m, float),
                              np.zeros((3, 3)))
        pi[-10:] += payload.toDynamicParameters()
    info = {"payload_mass_kg": payload_mass_kg,
            "payload_com_m": list(payload_com_m),
            "parameter_error_pct": parameter_error_pct}
    if pct == 0 and payload_mass_kg == 0:
        return robot.copy(), info
    return robot.with_parameters(pi), info


INERTIA_DRAWS = 100
"""Draws of a body's inertia errors before a percentage is judged too large for it."""


def _perturbed_inertia(rot: np.ndarray, pct: float, rng: np.random.Generator,
                       body: str) -> np.ndarray:
    """The rotational inertia (kg·m²) with each entry scaled by 1 + U(−pct, pct) (symmetric),
    redrawn until positive definite: a body with large products of inertia relative to its
    moments (the Panda's link 3) fails a single ±10 % draw now and then. A draw that is valid
    the first time is the one an earlier version made, so seeds keep their plants."""
    for _ in range(INERTIA_DRAWS):
        sym = np.zeros((3, 3))
        sym[np.triu_indices(3)] = rng.uniform(-pct, pct, 6)
        sym = sym + np.triu(sym, 1).T
        out = rot * (1 + sym)
        if np.linalg.eigvalsh(out).min() > 0:
            return out
    raise ConfigError(f"perturbation.parameter_error_pct = {100 * pct:g} makes the inertia of "
                      f"body {body!r} non-positive in {INERTIA_DRAWS} draws out of "
                      f"{INERTIA_DRAWS}; use a smaller percentage")


def friction_levels() -> dict[str, str]:
    """{coefficient: unit} of the friction coefficients that are force levels (N·m, e.g.
    Coulomb, or N·m·s/rad, viscous), drawn by `drawn_plant`; the shape coefficients (smoothing
    ε, Stribeck velocity, sigmoid slope and offset) are kept."""
    from .friction_terms import COEFFICIENTS
    return {c.name: c.unit for c in COEFFICIENTS.values() if c.unit.startswith("N·m")}


def drawn_plant(plant, rng: np.random.Generator, inertia_pct: float, friction_pct: float,
                armature_pct: float):
    """(plant, record): a draw of a `simulation.plant.PinocchioPlant` around `plant` for a
    Monte Carlo member — each link's mass, centre of mass and inertia entries scaled by
    1 + U(−inertia_pct, +inertia_pct) % (`perturbed_plant`), then the friction levels
    (`friction_levels`: one factor per joint and unit, so a joint's breakaway and Coulomb
    levels keep their ratio) and each nonzero armature J_m (kg·m², per joint) by
    1 + U(−pct, +pct) %. The actuator lag is kept; the plant is rebuilt as `type(plant)`.
    Draws happen only for what the plant has (a frictionless plant draws no friction), so a
    rigid plant's members are those of `perturbed_plant` alone. `record` is the member's
    plant as plain values (masses, armature, friction, lag)."""
    from dataclasses import replace as dc_replace

    robot, _ = perturbed_plant(plant.robot, 0.0, (0.0, 0.0, 0.0), inertia_pct, rng)
    friction = plant.friction
    n = robot.nv
    if friction is not None and friction_pct > 0:
        p = friction_pct / 100.0
        scaled, factors = {}, {}
        for name, unit in friction_levels().items():
            value = getattr(friction, name, None)
            if value is None:
                continue
            if unit not in factors:
                factors[unit] = 1 + rng.uniform(-p, p, n)
            scaled[name] = np.asarray(value, float) * factors[unit]
        friction = dc_replace(friction, **scaled)
    armature = np.asarray(robot.model.armature, float).copy()
    if armature_pct > 0 and np.any(armature > 0):
        armature = armature * (1 + rng.uniform(-armature_pct / 100.0, armature_pct / 100.0, n))
        robot = robot.copy()
        robot.model.armature[:] = armature
    drawn = type(plant)(robot, friction=friction,       # a plant of the same class (layers:
                        actuator_time_constant=plant.actuator_time_constant)  # no simulation)
    record = {"link_masses_kg": [float(robot.model.inertias[j].mass)
                                 for j in range(1, robot.model.njoints)],
              "armature_kgm2": armature.tolist(),
              "friction": None if friction is None else friction.to_dict(),
              "actuator_time_constant_s": (None if plant.actuator_time_constant is None
                                           else np.asarray(plant.actuator_time_constant).tolist())}
    return drawn, record
