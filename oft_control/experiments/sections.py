"""The typed sections of an experiment file: `ExperimentSpec` and one frozen dataclass per
TOML table, each field with its value kind; read and checked by `experiments.spec`.

The keys that are run settings (``[robot]``, ``[simulation]``, ``[trajectory]`` and
``[[controllers]]`` keys) are generated from the settings table (`settings.RUN_SETTINGS`:
its ``toml`` entries, their kinds, defaults and bounds), and `run_spec_values` turns a run's
sections back into `RunSpec` fields by the same table; the ``[plant]`` keys come from the
friction table (`model.friction_terms.COEFFICIENTS`).
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..controllers import CONTROLLER_CLASSES
from ..errors import ConfigError
from ..model.engines import DEFAULT_ENGINE
from ..model.friction_terms import COEFFICIENTS
from ..toml_input import is_finite_number
from .settings import RUN_SETTINGS, SAME, section_settings

if TYPE_CHECKING:
    from ..model.plant_spec import PlantSpec
    from ..simulation import SensorModel

MAX_RUNS = 100_000
"""Most runs one experiment may have (sweep points × Monte Carlo runs × controllers)."""
MAX_LABEL_CHARS = 64
"""Longest controller label / experiment name (they name folders; 255 bytes is the OS limit)."""
FOLDER_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")
"""What a folder-naming value (experiment name, controller label) may be."""

# --- typed sections ---------------------------------------------------------------------------
# Field kinds: "str", "int", "float", "bool", "floats" (list of numbers), "number_or_floats",
# "table" (free table checked later). Optional fields default to None (TOML has no null).
# A field made from a run setting names it in its metadata ("setting"): its bound and choices
# are checked when the section is read.

_TOML_KIND = {"str": "str", "float": "float", "int": "int", "floats": "floats", "choice": "str"}
"""The experiment key's kind of a setting's kind (a group's key names its own: toml_kind)."""


def _f(kind: str, default: Any = None, doc: str = "", setting: str | None = None) -> Any:
    return field(default=default, metadata={"kind": kind, "doc": doc, "setting": setting})


def setting_fields(section: str) -> list[tuple[str, Any, Any]]:
    """The dataclass fields of the run settings that are keys of `section` (in table order)."""
    out = []
    for s in section_settings(section):
        kind = s.toml_kind or _TOML_KIND[s.kind]
        default = s.default if s.toml_default is SAME else s.toml_default
        doc = s.help + (f" ({s.unit})" if s.unit and s.unit not in s.help else "")
        out.append((str(s.key), Any, _f(kind, default, doc, setting=s.name)))
    return out


def _section_class(name: str, own: list[tuple[str, Any, Any]], section: str, doc: str,
                   namespace: dict | None = None) -> Any:
    """A frozen section dataclass: its `own` fields, then the run settings of `section`."""
    return dataclasses.make_dataclass(
        name, own + setting_fields(section), frozen=True,
        namespace={"__module__": __name__, "__doc__": doc, **(namespace or {})})


@dataclass(frozen=True)
class ExperimentSection:
    """``[experiment]``: name (folder name), description, seed, output folder, local workers."""

    name: str = _f("str", "experiment")
    description: str = _f("str", "")
    seed: int = _f("int", 0)
    output: str | None = _f("str")
    workers: int = _f("int", 1)


RobotSection: Any = _section_class(
    "RobotSection", [], "robot",
    "``[robot]``: a loadable robot name or URDF path; torque limits τ_max, N·m (one per\n"
    "joint, or a table ``{joint = N·m}`` for the joints that lack one); ``package_dirs``\n"
    "(folders of ROS packages for ``package://`` meshes, relative to the file); ``lock_joints``\n"
    "(a table ``{joint = value}``, rad or m: e.g. a gripper, not a controlled joint).")
"""``[robot]``: the robot's run settings (`settings.RunSpec`: robot, torque_limit,
package_dirs, lock_joints)."""


def _trajectory_values(self) -> dict:
    """The `RunSpec` fields of the trajectory's own keys: trajectory (name or file) and
    waypoints as ((t, (q_1, …)), …) (its other keys are run settings: `run_spec_values`)."""
    out: dict[str, Any] = {}
    if self.name is not None or self.file is not None:
        out["trajectory"] = self.file if self.file is not None else self.name
    if self.waypoints is not None:
        out["waypoints"] = tuple((float(w["t"]), tuple(float(x) for x in w["q"]))
                                 for w in self.waypoints)
    return out


TrajectorySection: Any = _section_class(
    "TrajectorySection",
    [("name", str | None, _f("str")), ("file", str | None, _f("str")),
     ("waypoints", tuple | None, _f("tables"))], "trajectory",
    "``[trajectory]``: the desired trajectory: a name (None: the robot's default), a file\n"
    "(``.csv`` of t, q_<joint>… or ``.toml`` waypoints; relative to the experiment file) or\n"
    "waypoints ``[[trajectory.waypoints]] t = … (s), q = […] (rad)``; smoothing: knot spacing\n"
    "of the fit, s (0 interpolates; docs/trajectories.md); home (rad per joint) and amplitude\n"
    "(rad) of the ``home`` trajectory.", namespace={"own_values": _trajectory_values})
"""``[trajectory]``: name | file | waypoints, and the trajectory's run settings."""

SimulationSection: Any = _section_class(
    "SimulationSection", [], "simulation",
    "``[simulation]``: duration (s), RK4 step dt (s), q(0) − q_d(0) (rad), θ̂(0) = scale·θ,\n"
    "or theta0_file: a θ̂(0) file (``oft identify`` writes one; relative to the experiment\n"
    "file) that replaces scale·θ for the controllers without a model_scale of their own;\n"
    "error_bound (rad), log_every (steps), backend (``auto``, ``numba``, ``numpy``).")
"""``[simulation]``: the run settings of the simulation (`settings.RunSpec`)."""


@dataclass(frozen=True)
class SensorSection:
    """``[sensor]``: the `SensorModel` without its seed (the seed is a run's child seed)."""

    sample_rate_hz: float | None = _f("float")
    encoder_counts_per_rev: int | None = _f("int")
    noise_std_rad: float = _f("float", 0.0)
    delay_samples: int = _f("int", 0)


@dataclass(frozen=True)
class PerturbationSection:
    """``[perturbation]``: how the plant differs from the robot as loaded.

    payload_mass_kg: a point mass on the last link, kg; payload_com_m: its position in the
    last link's joint frame, m; parameter_error_pct: each link's mass, centre-of-mass
    coordinates and inertia entries (about the centre of mass) scaled by 1 + U(−x, x)/100.
    """

    payload_mass_kg: float = _f("float", 0.0)
    payload_com_m: tuple[float, ...] = _f("floats", (0.0, 0.0, 0.0))
    parameter_error_pct: float = _f("float", 0.0)


ControllerSection: Any = _section_class(
    "ControllerSection",
    [("name", str, _f("str", "")), ("label", str | None, _f("str")),
     ("model_scale", float | None, _f("float")), ("gains", dict, _f("table", None)),
     ("gain_scale", dict, _f("table", None))], "controllers",
    "``[[controllers]]``: name (registered), label (unique; default the name), preset (OFT\n"
    "gain preset), preset_file (a preset file, e.g. written by ``oft tune``, whose gains\n"
    "replace the default OFT gains; relative to the experiment file), model_scale (θ̂(0) or\n"
    "fixed model = scale · θ_nominal), gains (absolute values by name), gain_scale (factors by\n"
    "gain name), adapt_friction, coulomb_smoothing, sizing_omega.")
"""``[[controllers]]``: an entry's own keys and the controllers' run settings."""


def _plant_spec(self, n: int | None = None, base: str | None = None) -> PlantSpec:
    """The `PlantSpec` of this section (a relative URDF resolved against `base`)."""
    from ..model.plant_spec import PlantSpec

    coefficients = {c.name: getattr(self, c.key) for c in COEFFICIENTS.values()
                    if getattr(self, c.key) is not None}

    def vector(value):
        if value is None:
            return None
        return tuple(value) if isinstance(value, list) else (float(value),) * (n or 1)
    urdf = self.urdf
    if urdf is not None and base is not None and not Path(urdf).is_absolute():
        urdf = str(Path(base).parent / urdf)
    return PlantSpec(engine=self.engine, friction=self.friction,
                     friction_terms=self.friction_model, friction_coefficients=coefficients,
                     armature=vector(self.armature),
                     actuator_time_constant=vector(self.actuator_time_constant), urdf=urdf)


PlantSection: Any = dataclasses.make_dataclass(
    "PlantSection",
    [("engine", str, _f("str", DEFAULT_ENGINE)), ("friction", str | None, _f("str")),
     ("friction_model", str | None, _f("str")),
     *((c.key, list | float | None, _f("number_or_floats", doc=f"{c.symbol}, {c.unit}"))
       for c in COEFFICIENTS.values()),
     ("armature", list | float | None, _f("number_or_floats")),
     ("actuator_time_constant", list | float | None, _f("number_or_floats")),
     ("urdf", str | None, _f("str"))],
    namespace={"plant_spec": _plant_spec, "__module__": __name__, "__doc__": (
        "``[plant]``: what the arm really is (docs/theory.md §7; `plant_spec.PlantSpec`).\n\n"
        "engine (``pinocchio`` | ``mujoco``); friction: a preset (``cicese_two_link``, "
        "``panda_sigmoid``) or ``urdf``; or friction_model (terms joined by ``+``) with the "
        "coefficients of `friction_terms.COEFFICIENTS` under their keys (one value or one per "
        "joint); armature (kg·m² per joint); actuator_time_constant (s per joint); urdf (a "
        "plant URDF with the model's joints, relative to the experiment file).")},
    frozen=True)
"""``[plant]``: the engine, friction (a preset, or terms and the coefficients of the friction
table under their TOML keys), armature, actuator lag and plant URDF."""


@dataclass(frozen=True)
class MonteCarloSection:
    """``[monte_carlo]``: number of samples (each with its own child seed)."""

    runs: int = _f("int", 1)


@dataclass(frozen=True)
class ExperimentSpec:
    """A whole experiment file, typed. `sweep` maps dotted keys to their grid values.
    (The sections made from the settings table are typed `Any`: generated classes.)"""

    experiment: ExperimentSection
    robot: Any
    trajectory: Any
    simulation: Any
    sensor: SensorSection
    perturbation: PerturbationSection
    plant: Any
    controllers: tuple[Any, ...]
    sweep: dict
    monte_carlo: MonteCarloSection
    source: str = "<experiment>"
    raw: dict = field(default_factory=dict, repr=False, compare=False)


SECTIONS: dict[str, Any] = {
    "experiment": ExperimentSection, "robot": RobotSection, "trajectory": TrajectorySection,
    "simulation": SimulationSection, "sensor": SensorSection,
    "perturbation": PerturbationSection, "plant": PlantSection,
    "monte_carlo": MonteCarloSection,
}
"""Single-table sections and their dataclasses (``controllers`` and ``sweep`` are special)."""

GAIN_SIZES: dict[str, dict[str, str]] = {name: cls.gains_class.field_sizes()
                                         for name, cls in CONTROLLER_CLASSES.items()}
"""Gain names of each controller and their sizes (joint / parameter / scalar)."""

_KIND_TEXT = {"str": "a string", "int": "a whole number", "float": "a number",
              "floats": "a list of numbers", "number_or_floats": "a number or a list of numbers",
              "table": "a table", "tables": "a list of tables", "strs": "a list of strings",
              "numbers": "a table of numbers {name = number}",
              "floats_or_numbers": "a list of numbers or a table {name = number}"}


def _convert(value, kind: str, where: str):
    """Check one TOML value against a field kind; return the typed value or raise."""
    def bad():
        return ConfigError(f"{where}: expected {_KIND_TEXT[kind]}, got {value!r} "
                           f"({type(value).__name__})")
    if kind == "str":
        if not isinstance(value, str):
            raise bad()
        return value
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad()
        return value
    if kind == "float":
        if not is_finite_number(value):
            raise bad()
        return float(value)
    if kind == "floats":
        if not isinstance(value, list) or not value or not all(
                is_finite_number(v) for v in value):
            raise bad()
        return tuple(float(v) for v in value)
    if kind == "number_or_floats":
        if is_finite_number(value):
            return float(value)
        return list(_convert(value, "floats", where))
    if kind == "table":
        if not isinstance(value, dict):
            raise bad()
        return dict(value)
    if kind == "tables":
        if not isinstance(value, list) or not value or not all(isinstance(v, dict)
                                                               for v in value):
            raise bad()
        return tuple(dict(v) for v in value)
    if kind == "strs":
        if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
            raise bad()
        return tuple(value)
    if kind == "numbers":
        if not isinstance(value, dict) or not value or not all(
                is_finite_number(v) for v in value.values()):
            raise bad()
        return {str(k): float(v) for k, v in value.items()}
    if kind == "floats_or_numbers":
        return _convert(value, "numbers" if isinstance(value, dict) else "floats", where)
    raise AssertionError(kind)


def _section(cls, table, where: str):
    """Build a section dataclass from a TOML table, rejecting unknown keys and wrong types."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: expected a table, got {table!r}")
    names = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - set(names))
    if unknown:
        raise ConfigError(f"{where}: unknown key {unknown[0]!r}; valid keys: {sorted(names)}")
    values = {}
    for k, v in table.items():
        values[k] = _convert(v, names[k].metadata["kind"], f"{where}.{k}")
        name = names[k].metadata.get("setting")
        problem = RUN_SETTINGS[name].problem(values[k]) if name else None
        if problem:
            raise ConfigError(f"{where}.{k} = {values[k]!r}: {problem}", value=values[k])
    return cls(**values)


def sensor_model(section: SensorSection, seed: int) -> SensorModel:
    """The `SensorModel` of a run (its noise seed is the run's child seed)."""
    from ..simulation import SensorModel

    return SensorModel(sample_rate_hz=section.sample_rate_hz,
                       encoder_counts_per_rev=section.encoder_counts_per_rev,
                       noise_std_rad=section.noise_std_rad, delay_samples=section.delay_samples,
                       seed=seed % 2 ** 32)


def run_spec_values(spec: ExperimentSpec, ctrl: Any, source: str | None = None) -> dict:
    """The `RunSpec` fields of one controller entry `ctrl` of `spec`: every run setting that
    is an experiment key (`settings.RUN_SETTINGS`, given keys only: the rest keep the
    `RunSpec` defaults), the trajectory's name/file/waypoints, the sensor (seed 0: a run's
    own seed is its child seed) and the plant (a relative URDF against `source`). The
    controller stays the `RunSpec` default (the OFT setup every entry's law is built from,
    `experiments.build`), so the entries of one grid point share one built run."""
    values: dict[str, Any] = {}
    for s in RUN_SETTINGS.values():
        if s.section is None:
            continue
        table = ctrl if s.section == "controllers" else getattr(spec, s.section)
        value = getattr(table, str(s.key))
        if value is not None:
            values[s.name] = value
    values.update(spec.trajectory.own_values(), sensor=sensor_model(spec.sensor, 0),
                  plant=spec.plant.plant_spec(base=source))
    return values
