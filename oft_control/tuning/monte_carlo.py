"""The Monte Carlo set every `oft tune` candidate is judged on.

Member 0 is the nominal plant (the run's, `PlantSpec`: engine, friction, armature, actuator
lag, plant URDF), noise seed `seed`, starting on the trajectory. Member m ≥ 1 is a draw of that
plant (`model.variants.drawn_plant`, ranges in `PlantUncertainty`): each link's mass,
centre-of-mass coordinates and inertia entries scaled by 1 + U(−10 %, +10 %), each friction
level and each nonzero armature by 1 + U(−50 %, +50 %) (the actuator lag kept), noise seed
`seed + m`, and an initial offset q(0) − q_d(0) drawn from U(−q0_spread, +q0_spread) rad per
joint. Every drawn plant must still be able to follow the trajectory (`check_feasibility`):
checked before any run. Each member's plant is recorded in `Member.info` (the report lists it).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np

from ..controllers.feasibility import check_feasibility
from ..errors import ConfigError, OftError
from ..model.engines import DEFAULT_ENGINE, engine_named
from ..simulation import SimulationOptions
from ..simulation.plant import PinocchioPlant
from .limits import (  # noqa: F401  (the defaults, re-exported)
    ARMATURE_ERROR_PCT,
    FRICTION_ERROR_PCT,
    PARAMETER_ERROR_PCT,
    Q0_SPREAD_RAD,
)


@dataclass(frozen=True)
class PlantUncertainty:
    """The ranges members m ≥ 1 are drawn from (uniform, ± around the nominal plant).

    Attributes:
        inertia_pct: link masses, centres of mass and inertias, % (0 ≤ x < 100).
        friction_pct: friction levels (viscous, Coulomb, static, sigmoid amplitude), %
            (0 … 100).
        armature_pct: rotor inertia J_m of each joint, % (0 … 100).
        q0_spread: initial offset q(0) − q_d(0) per joint, rad (0 ≤ x ≤ 1).
    """

    inertia_pct: float = PARAMETER_ERROR_PCT
    friction_pct: float = FRICTION_ERROR_PCT
    armature_pct: float = ARMATURE_ERROR_PCT
    q0_spread: float = Q0_SPREAD_RAD

    FLAGS = {"inertia_pct": "--inertia-error", "friction_pct": "--friction-error",
             "armature_pct": "--armature-error", "q0_spread": "--q0-spread"}

    def __post_init__(self) -> None:
        for name, flag in self.FLAGS.items():
            value = getattr(self, name)
            top, unit = (1.0, "rad") if name == "q0_spread" else (100.0, "%")
            ok = (isinstance(value, (int, float)) and not isinstance(value, bool)
                  and math.isfinite(value) and 0 <= value <= top
                  and not (name == "inertia_pct" and value >= 100))
            if not ok:
                valid = ("0 ≤ x < 100 (a link's mass may not reach 0)" if name == "inertia_pct"
                         else f"0 … {top:g} {unit}")
                raise ConfigError(f"{flag} {value!r} (plant uncertainty {name}): expected a "
                                  f"finite number in {valid}", value=value, valid=valid)
            object.__setattr__(self, name, float(value))

    def to_dict(self) -> dict:
        """JSON-ready copy."""
        return asdict(self)

    def summary(self) -> str:
        """One line for people."""
        return (f"±{self.inertia_pct:g} % inertial parameters, ±{self.friction_pct:g} % "
                f"friction, ±{self.armature_pct:g} % armature, ±{self.q0_spread:g} rad initial "
                f"offsets, noise seeds")


@dataclass
class Member:
    """One Monte Carlo member: the plant it runs on, the engine that runs it, its options
    (noise seed, q(0)) and its record (`info`: the plant drawn, the offset)."""

    plant: PinocchioPlant
    options: SimulationOptions
    info: dict
    engine: str = DEFAULT_ENGINE


def check_uncertainty(engine: str, uncertainty: PlantUncertainty, size: int) -> None:
    """Refuse what `oft tune` cannot draw on `engine`: a stepping engine (MuJoCo) compiles the
    URDF's own inertias, so drawn inertias cannot be honoured there."""
    if size > 1 and uncertainty.inertia_pct > 0 and engine_named(engine).kind == "stepping":
        raise ConfigError(f"--inertia-error {uncertainty.inertia_pct:g}: the {engine} plant "
                          f"compiles the URDF's own inertias, so oft tune cannot draw them on "
                          f"it; give --inertia-error 0 (friction, armature, offsets and noise "
                          f"seeds are still drawn) or --plant pinocchio",
                          value=uncertainty.inertia_pct, valid=0)


def monte_carlo_members(built, size: int, seed: int = 0,
                        uncertainty: PlantUncertainty | None = None) -> list[Member]:
    """`size` members around a `scenarios.BuiltRun` (its plant, trajectory and options)."""
    from ..model.variants import drawn_plant

    u = uncertainty if uncertainty is not None else PlantUncertainty()
    if isinstance(size, bool) or int(size) != size or size < 1:
        raise ConfigError(f"Monte Carlo size {size!r}: expected a whole number ≥ 1 (each "
                          f"candidate is judged by its worst member)", value=size)
    engine = built.spec.plant.engine
    check_uncertainty(engine, u, int(size))
    rng = np.random.default_rng(seed)
    n = built.robot.nv
    nominal = built.plant
    members = [Member(nominal, replace(built.options, sensor=replace(
        built.options.sensor, seed=seed)), {"member": 0, "nominal": True, "seed": seed,
                                            "plant": plant_record(nominal)}, engine)]
    for m in range(1, int(size)):
        plant, record = drawn_plant(nominal, rng, u.inertia_pct, u.friction_pct,
                                    u.armature_pct)
        try:
            check_feasibility(plant.robot, built.trajectory, built.options.duration)
        except OftError as exc:
            raise exc.located(f"Monte Carlo member {m} ({u.summary()})") from None
        offset = rng.uniform(-u.q0_spread, u.q0_spread, n)
        options = replace(built.options, q0_offset=tuple(offset.tolist()),
                          sensor=replace(built.options.sensor, seed=seed + m)).validated(n)
        members.append(Member(plant, options, {"member": m, "seed": seed + m,
                                               "q0_offset_rad": offset.tolist(),
                                               "plant": record}, engine))
    return members


def plant_record(plant: PinocchioPlant) -> dict:
    """A plant as plain values (the `drawn_plant` record's keys)."""
    model = plant.robot.model
    return {"link_masses_kg": [float(model.inertias[j].mass) for j in range(1, model.njoints)],
            "armature_kgm2": np.asarray(model.armature, float).tolist(),
            "friction": None if plant.friction is None else plant.friction.to_dict(),
            "actuator_time_constant_s": (None if plant.actuator_time_constant is None
                                         else plant.actuator_time_constant.tolist())}
