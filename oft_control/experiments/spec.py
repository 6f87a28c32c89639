"""Experiment files (TOML) read into typed dataclasses, expanded into runs, and runs built.

An experiment is one robot and trajectory, a list of controllers, a sensor model, a model
perturbation, and optionally a sweep grid and/or a Monte Carlo count::

    [experiment]                     name, description, seed, output, workers
    [robot]                          name, torque_limit, package_dirs, lock_joints
    [trajectory]                     name | file (.csv/.toml) | [[trajectory.waypoints]] t, q;
                                     smoothing; home, amplitude (of the home trajectory)
    [simulation]                     duration, dt, q0_offset, theta0_scale, theta0_file, error_bound
    [sensor]                         sample_rate_hz, encoder_counts_per_rev, noise_std_rad, delay_samples
    [perturbation]                   payload_mass_kg, payload_com_m, parameter_error_pct
    [plant]                          engine, friction / friction_model + coefficients, armature,
                                     actuator_time_constant, urdf
    [[controllers]]                  name, label, preset, preset_file, model_scale,
                                     adapt_friction, coulomb_smoothing, [gains], [gain_scale]
    [sweep]                          "dotted.key" = [value, value, …]   (grid: cross product)
    [monte_carlo]                    runs

Every key is checked before any run starts: unknown keys, wrong types, unknown controllers,
gains of the wrong length and infeasible trajectories are reported with the file, the key and
what is expected (`ConfigError`).

Runs are numbered ``index = (sample · points + point) · len(controllers) + controller`` (sample
outermost, so adding Monte Carlo samples keeps every earlier run's index). The
random draws of a run (parameter errors, measurement noise) come from
``SeedSequence(seed, spawn_key=(sample,))``: they depend only on the experiment seed and the
absolute Monte Carlo sample index, so any run can be re-run alone, and all controllers of one
sample see the same plant and the same noise (common random numbers).

Runs are made concrete (robot, perturbed plant, controller, options) by `experiments.build`.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import itertools
import json
import logging
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..controllers import CONTROLLER_CLASSES
from ..errors import MAX_SEED, ConfigError
from ..model.engines import DEFAULT_ENGINE
from ..model.friction_terms import COEFFICIENTS
from ..toml_input import read_toml
from ..trajectory_file import trajectory_file_digests
from .inputs import (input_file_digest, plant_urdf_digest, preset_file_digest,
                     resolve_relative_paths, run_inputs)
from ..simulation import SensorModel, SimulationOptions

log = logging.getLogger(__name__)

MAX_RUNS = 100_000
"""Most runs one experiment may have (sweep points × Monte Carlo runs × controllers)."""
MAX_LABEL_CHARS = 64
"""Longest controller label / experiment name (they name folders; 255 bytes is the OS limit)."""
_FOLDER_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")

# --- typed sections ---------------------------------------------------------------------------
# Field kinds: "str", "int", "float", "bool", "floats" (list of numbers), "number_or_floats",
# "table" (free table checked later). Optional fields default to None (TOML has no null).


def _f(kind: str, default: Any = None, doc: str = ""):
    return field(default=default, metadata={"kind": kind, "doc": doc})


@dataclass(frozen=True)
class ExperimentSection:
    """``[experiment]``: name (folder name), description, seed, output folder, local workers."""

    name: str = _f("str", "experiment")
    description: str = _f("str", "")
    seed: int = _f("int", 0)
    output: str | None = _f("str")
    workers: int = _f("int", 1)


@dataclass(frozen=True)
class RobotSection:
    """``[robot]``: a loadable robot name or URDF path; torque limits τ_max, N·m (one per
    joint, or a table ``{joint = N·m}`` for the joints that lack one); ``package_dirs``
    (folders of ROS packages for ``package://`` meshes, relative to the file); ``lock_joints``
    (a table ``{joint = value}``, rad or m: e.g. a gripper, not a controlled joint)."""

    name: str = _f("str", "two_link")
    torque_limit: tuple[float, ...] | dict | None = _f("floats_or_numbers")
    package_dirs: tuple[str, ...] = _f("strs", ())
    lock_joints: dict | None = _f("numbers")


@dataclass(frozen=True)
class TrajectorySection:
    """``[trajectory]``: the desired trajectory: a name (None: the robot's default), a file
    (``.csv`` of t, q_<joint>… or ``.toml`` waypoints; relative to the experiment file) or
    waypoints ``[[trajectory.waypoints]] t = … (s), q = […] (rad)``; smoothing: knot spacing
    of the fit, s (0 interpolates; docs/trajectories.md); home (rad per joint) and amplitude
    (rad) of the ``home`` trajectory."""

    name: str | None = _f("str")
    file: str | None = _f("str")
    waypoints: tuple | None = _f("tables")
    smoothing: float | None = _f("float")
    home: tuple[float, ...] | None = _f("floats")
    amplitude: float | None = _f("float")

    def run_spec_values(self) -> dict:
        """The `RunSpec` fields this section sets (trajectory, waypoints, smoothing, home,
        amplitude); waypoints as ((t, (q_1, …)), …)."""
        out = {k: getattr(self, k) for k in ("smoothing", "home", "amplitude")
               if getattr(self, k) is not None}
        if self.name is not None or self.file is not None:
            out["trajectory"] = self.file if self.file is not None else self.name
        if self.waypoints is not None:
            out["waypoints"] = tuple((float(w["t"]), tuple(float(x) for x in w["q"]))
                                     for w in self.waypoints)
        return out


@dataclass(frozen=True)
class SimulationSection:
    """``[simulation]``: duration (s), RK4 step dt (s), q(0) − q_d(0) (rad), θ̂(0) = scale·θ,
    or theta0_file: a θ̂(0) file (``oft identify`` writes one; relative to the experiment
    file) that replaces scale·θ for the controllers without a model_scale of their own."""

    duration: float = _f("float", 20.0)
    dt: float = _f("float", 1e-3)
    q0_offset: tuple[float, ...] | None = _f("floats")
    theta0_scale: float = _f("float", 0.8)
    theta0_file: str | None = _f("str")
    error_bound: float = _f("float", math.pi)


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


@dataclass(frozen=True)
class ControllerSection:
    """``[[controllers]]``: name (registered), label (unique; default the name), preset (OFT
    gain preset), preset_file (a preset file, e.g. written by ``oft tune``, whose gains replace
    the default OFT gains; relative to the experiment file), model_scale (θ̂(0) or fixed
    model = scale · θ_nominal), gains (absolute values by name), gain_scale (factors by gain
    name)."""

    name: str = _f("str", "")
    label: str | None = _f("str")
    preset: str | None = _f("str")
    preset_file: str | None = _f("str")
    model_scale: float | None = _f("float")
    gains: dict = _f("table", None)
    gain_scale: dict = _f("table", None)
    adapt_friction: str | None = _f("str")
    coulomb_smoothing: float = _f("float", 0.01)


def _plant_spec(self, n: int | None = None, base: str | None = None):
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


PlantSection = dataclasses.make_dataclass(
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
    """A whole experiment file, typed. `sweep` maps dotted keys to their grid values."""

    experiment: ExperimentSection
    robot: RobotSection
    trajectory: TrajectorySection
    simulation: SimulationSection
    sensor: SensorSection
    perturbation: PerturbationSection
    plant: PlantSection
    controllers: tuple[ControllerSection, ...]
    sweep: dict
    monte_carlo: MonteCarloSection
    source: str = "<experiment>"
    raw: dict = field(default_factory=dict, repr=False, compare=False)


SECTIONS: dict[str, type] = {
    "experiment": ExperimentSection, "robot": RobotSection, "trajectory": TrajectorySection,
    "simulation": SimulationSection, "sensor": SensorSection,
    "perturbation": PerturbationSection, "plant": PlantSection,
    "monte_carlo": MonteCarloSection,
}
"""Single-table sections and their dataclasses (``controllers`` and ``sweep`` are special)."""

GAIN_SIZES: dict[str, dict[str, str]] = {name: cls.gains_class.field_sizes()
                                         for name, cls in CONTROLLER_CLASSES.items()}
"""Gain names of each controller and their sizes (joint / parameter / scalar)."""

_OFT_NAMES = ("adaptive_oft", "oft_fixed_model")

_KIND_TEXT = {"str": "a string", "int": "a whole number", "float": "a number",
              "floats": "a list of numbers", "number_or_floats": "a number or a list of numbers",
              "table": "a table", "tables": "a list of tables", "strs": "a list of strings",
              "numbers": "a table of numbers {name = number}",
              "floats_or_numbers": "a list of numbers or a table {name = number}"}


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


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
        if not _is_number(value) or not math.isfinite(value):
            raise bad()
        return float(value)
    if kind == "floats":
        if not isinstance(value, list) or not value or not all(
                _is_number(v) and math.isfinite(v) for v in value):
            raise bad()
        return tuple(float(v) for v in value)
    if kind == "number_or_floats":
        if _is_number(value) and math.isfinite(value):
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
                _is_number(v) and math.isfinite(v) for v in value.values()):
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
    values = {k: _convert(v, names[k].metadata["kind"], f"{where}.{k}") for k, v in table.items()}
    return cls(**values)


def _controller_section(table, where: str) -> ControllerSection:
    c = _section(ControllerSection, table, where)
    if c.name not in CONTROLLER_CLASSES:
        raise ConfigError(f"{where}.name = {c.name!r}: unknown controller; valid: "
                          f"{sorted(CONTROLLER_CLASSES)}")
    sizes = GAIN_SIZES[c.name]
    for group in ("gains", "gain_scale"):
        table_g = getattr(c, group) or {}
        for key, value in table_g.items():
            if key not in sizes:
                raise ConfigError(f"{where}.{group}.{key}: unknown gain of {c.name}; valid: "
                                  f"{sorted(sizes)}")
            kind = "float" if group == "gain_scale" else (
                "float" if sizes[key] == "scalar" else "number_or_floats")
            table_g[key] = _convert(value, kind, f"{where}.{group}.{key}")
    for key in ("preset", "preset_file"):
        if getattr(c, key) is not None and c.name not in _OFT_NAMES:
            raise ConfigError(f"{where}.{key}: only {list(_OFT_NAMES)} take a gain preset "
                              f"(baseline gains derive from the OFT preset; set [gains] "
                              f"instead)")
    if c.preset is not None and c.preset_file is not None:
        raise ConfigError(f"{where}: give preset = {c.preset!r} or preset_file = "
                          f"{c.preset_file!r}, not both")
    label = c.label or c.name
    if not _FOLDER_NAME.fullmatch(label) or len(label) > MAX_LABEL_CHARS:
        raise ConfigError(f"{where}.label = {label!r}: expected at most {MAX_LABEL_CHARS} "
                          f"letters, digits, '_', '.', '-' (it names the run's folder)")
    return dataclasses.replace(c, label=label, gains=c.gains or {},
                               gain_scale=c.gain_scale or {})


def parse_experiment(data: dict, source: str = "<experiment>") -> ExperimentSpec:
    """An `ExperimentSpec` from a parsed TOML document (``source`` names it in errors)."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a TOML document (a table)")
    known = set(SECTIONS) | {"controllers", "sweep"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ConfigError(f"{source}: unknown key {unknown[0]!r}; valid top-level keys: "
                          f"{sorted(known)}")
    sections = {name: _section(cls, data.get(name, {}), f"{source}: {name}")
                for name, cls in SECTIONS.items()}
    ctrl_tables = data.get("controllers")
    if not isinstance(ctrl_tables, list) or not ctrl_tables:
        raise ConfigError(f"{source}: controllers: expected at least one [[controllers]] table "
                          f"(valid names: {sorted(CONTROLLER_CLASSES)})")
    controllers = tuple(_controller_section(t, f"{source}: controllers[{i}]")
                        for i, t in enumerate(ctrl_tables))
    labels = [c.label for c in controllers]
    dup = sorted({x for x in labels if labels.count(x) > 1})
    if dup:
        raise ConfigError(f"{source}: controllers: label {dup[0]!r} is used twice; give each "
                          f"[[controllers]] entry a unique label")
    sweep = data.get("sweep", {})
    if not isinstance(sweep, dict):
        raise ConfigError(f"{source}: sweep: expected a table of \"dotted.key\" = [values]")
    for key, values in sweep.items():
        if not isinstance(values, list) or not values:
            raise ConfigError(f"{source}: sweep.{key!r}: expected a non-empty list of values")
    _check_run_count(source, [len(v) for v in sweep.values()], sections["monte_carlo"].runs,
                     len(controllers))
    spec = ExperimentSpec(**sections, controllers=controllers, sweep=dict(sweep), source=source,
                          raw=copy.deepcopy(data))
    _check_sections(spec)
    for key, values in sweep.items():
        if str(key).split(".")[0] in ("experiment", "monte_carlo"):
            raise ConfigError(f"{source}: sweep.{key!r}: experiment.* and monte_carlo.* are "
                              f"fixed for the whole experiment (sweep robot, trajectory, "
                              f"simulation, sensor, perturbation or controllers keys)")
        if not isinstance(values, list) or not values:
            raise ConfigError(f"{source}: sweep.{key!r}: expected a non-empty list of values")
        for v in values:                     # each grid value must make a valid file
            try:
                _apply_point(spec, {key: v})
            except ConfigError as exc:
                detail = str(exc).removeprefix(f"{source}: ")
                raise ConfigError(f"{source}: sweep key {key!r} = {v!r}: {detail}") from None
    return spec


def count_runs(sweep_lengths: list[int], samples: int, controllers: int) -> int:
    """Number of runs: product of the sweep lengths × Monte Carlo samples × controllers."""
    return math.prod(sweep_lengths) * max(samples, 0) * controllers


def _check_run_count(source: str, sweep_lengths: list[int], samples: int,
                     controllers: int) -> None:
    """Refuse an experiment of more than `MAX_RUNS` runs (counted, not expanded)."""
    total = count_runs(sweep_lengths, samples, controllers)
    if total > MAX_RUNS:
        grid = (" × ".join(str(n) for n in sweep_lengths) + " sweep points") if sweep_lengths \
            else "no sweep"
        raise ConfigError(f"{source}: {total:,} runs ({grid} × {samples:,} "
                          f"monte_carlo.runs × {controllers} controllers); at most {MAX_RUNS:,} "
                          f"runs per experiment: split it into several experiment files")


def _check_sections(spec: ExperimentSpec) -> None:
    src = spec.source
    e, s, m = spec.experiment, spec.simulation, spec.monte_carlo
    if e.seed < 0 or e.seed > MAX_SEED:
        raise ConfigError(f"{src}: experiment.seed = {e.seed}: expected a whole number in "
                          f"0 … 2**32 − 1 ({MAX_SEED})")
    if not _FOLDER_NAME.fullmatch(e.name) or len(e.name) > MAX_LABEL_CHARS:
        raise ConfigError(f"{src}: experiment.name = {e.name!r}: expected a plain folder name of "
                          f"at most {MAX_LABEL_CHARS} letters, digits, '_', '.', '-' (it names "
                          f"the folder results/<name>; use [experiment] output for a path)")
    if e.workers < 1:
        raise ConfigError(f"{src}: experiment.workers = {e.workers}: expected a whole number ≥ 1")
    if m.runs < 1:
        raise ConfigError(f"{src}: monte_carlo.runs = {m.runs}: expected a whole number ≥ 1")
    if s.theta0_scale < 0:
        raise ConfigError(f"{src}: simulation.theta0_scale = {s.theta0_scale}: expected ≥ 0")
    p = spec.perturbation
    if p.payload_mass_kg < 0:
        raise ConfigError(f"{src}: perturbation.payload_mass_kg = {p.payload_mass_kg}: expected ≥ 0")
    if len(p.payload_com_m) != 3:
        raise ConfigError(f"{src}: perturbation.payload_com_m = {list(p.payload_com_m)}: "
                          f"expected 3 numbers (x, y, z in m)")
    if not 0 <= p.parameter_error_pct < 100:
        raise ConfigError(f"{src}: perturbation.parameter_error_pct = {p.parameter_error_pct}: "
                          f"expected a percentage in [0, 100)")
    _check_trajectory(spec.trajectory, f"{src}: trajectory")
    for i, c in enumerate(spec.controllers):
        if c.model_scale is not None and c.model_scale < 0:
            raise ConfigError(f"{src}: controllers[{i}].model_scale = {c.model_scale}: "
                              f"expected ≥ 0")
    try:
        sensor_model(spec.sensor, 0)
    except ConfigError as exc:
        raise exc.located(f"{src}: sensor") from None
    try:
        spec.plant.plant_spec()
    except ConfigError as exc:
        raise exc.located(f"{src}: plant") from None
    d, rate = spec.sensor.delay_samples, spec.sensor.sample_rate_hz
    if rate is not None and d > s.duration * rate:
        raise ConfigError(f"{src}: sensor.delay_samples = {d}: longer than the run "
                          f"({s.duration:g} s at {rate:g} Hz is {s.duration * rate:.0f} samples); "
                          f"expected at most {s.duration * rate:.0f}")
    if s.dt > 0 and s.duration > 0:          # at least 1 joint and 1 parameter: a lower bound
        try:
            options = SimulationOptions(duration=s.duration, dt=min(s.dt, s.duration),
                                        sensor=sensor_model(spec.sensor, 0))
            options.validated(1).check_memory(1, 1, 1)   # steps, sample period, memory
        except ConfigError as exc:
            raise exc.located(f"{src}: simulation") from None


def _check_trajectory(section: TrajectorySection, where: str) -> None:
    """One of name, file and waypoints; waypoints shaped {t = number, q = [numbers]};
    smoothing ≥ 0; home and amplitude only with the home trajectory."""
    given = [k for k in ("name", "file", "waypoints") if getattr(section, k) is not None]
    name = section.name or ""
    if name.lower().endswith((".csv", ".toml")) or "/" in name or "\\" in name:
        raise ConfigError(f"{where}.name = {name!r}: a trajectory file is given as file = "
                          f"{name!r} (relative to the experiment file)")
    if len(given) > 1:
        raise ConfigError(f"{where}: give one of name, file and waypoints; got {given}")
    for i, w in enumerate(section.waypoints or ()):
        t, q = w.get("t"), w.get("q")
        if set(w) != {"t", "q"} or not _is_number(t) or not math.isfinite(t) \
                or not isinstance(q, list) or not q \
                or not all(_is_number(x) and math.isfinite(x) for x in q):
            raise ConfigError(f"{where}.waypoints[{i}] = {w!r}: expected t = a number (s) and "
                              f"q = a list of numbers (rad, one per joint)")
    if section.smoothing is not None and section.smoothing < 0:
        raise ConfigError(f"{where}.smoothing = {section.smoothing}: expected a knot spacing "
                          f"≥ 0 s (0 interpolates every sample)")
    if section.smoothing is not None and not (section.file or section.waypoints):
        raise ConfigError(f"{where}.smoothing: applies to a file or waypoints only")
    if section.amplitude is not None and section.amplitude <= 0:
        raise ConfigError(f"{where}.amplitude = {section.amplitude}: expected a number > 0 (rad)")
    for key in ("home", "amplitude"):
        if getattr(section, key) is not None and (section.file or section.waypoints
                                                  or section.name not in (None, "home")):
            raise ConfigError(f"{where}.{key}: applies to the 'home' trajectory only")


def load_experiment(path: str | Path) -> ExperimentSpec:
    """Read and check an experiment file (TOML)."""
    path = Path(path)
    data = read_toml(path, "experiment file")
    resolve_relative_paths(data, path.parent)
    return parse_experiment(data, str(path))


# --- sweep points -----------------------------------------------------------------------------

def _substituted(spec: ExperimentSpec, point: dict) -> dict:
    """The file's tables with the point's values written in (and no sweep table)."""
    data = copy.deepcopy(spec.raw)
    data.pop("sweep", None)
    for key, value in point.items():
        parts = key.split(".")
        where = f"{spec.source}: sweep key {key!r}"
        if parts[0] == "controllers":
            if len(parts) < 3:
                raise ConfigError(f"{where}: write controllers.<label>.<key>[.<gain>]")
            matches = [t for t in data.get("controllers", [])
                       if isinstance(t, dict) and t.get("label", t.get("name")) == parts[1]]
            if not matches:
                raise ConfigError(f"{where}: no controller with label {parts[1]!r}; labels: "
                                  f"{[c.label for c in spec.controllers]}")
            target, rest = matches[0], parts[2:]
        elif parts[0] in SECTIONS and len(parts) == 2:
            target, rest = data.setdefault(parts[0], {}), parts[1:]
        else:
            raise ConfigError(f"{where}: expected <section>.<key> with a section in "
                              f"{sorted(SECTIONS)}, or controllers.<label>.<key>[.<gain>]")
        for part in rest[:-1]:
            target = target.setdefault(part, {})
            if not isinstance(target, dict):
                raise ConfigError(f"{where}: {part!r} is not a table")
        target[rest[-1]] = value
    return data


def _apply_point(spec: ExperimentSpec, point: dict) -> ExperimentSpec:
    """The spec of one grid point (checked like the file itself)."""
    if not point:
        return spec
    try:
        return parse_experiment(_substituted(spec, point), spec.source)
    except ConfigError as exc:
        raise ConfigError(f"{exc} (sweep point {point})") from None


def sweep_points(spec: ExperimentSpec) -> list[dict]:
    """The grid points, in order (the last key varies fastest); [{}] without a sweep."""
    keys = list(spec.sweep)
    return [dict(zip(keys, combo)) for combo in itertools.product(*(spec.sweep[k] for k in keys))]


# --- runs -------------------------------------------------------------------------------------

@dataclass(frozen=True)
class RunConfig:
    """One run: plain values (picklable, JSON-ready) that `build_experiment_run` makes concrete.

    Attributes:
        index: absolute run index (see the module docstring).
        run_id: the run's folder name, ``<index>-<label>``.
        point_index, point: sweep grid point (its index and {dotted key: value}).
        sample: Monte Carlo sample index; seed: its child seed (perturbation and noise).
        label: the controller entry's label; controller: its registered name.
        document: the experiment file's tables with the point's values substituted.
        inputs: digests of what the run reads besides the document (`run_inputs`: the
            robot's URDF and meshes, the package version).
    """

    index: int
    run_id: str
    point_index: int
    point: dict
    sample: int
    seed: int
    label: str
    controller: str
    document: dict
    inputs: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-ready copy."""
        return dataclasses.asdict(self)

    def digest(self) -> str:
        """A hash of everything that determines the run (compared when resuming).

        Covered: the document, the robot's files and the package version (`inputs`).
        Left out: the experiment's name, description, output and workers, and the number of
        Monte Carlo samples (adding samples does not change the earlier ones)."""
        d = self.to_dict()
        doc = dict(d["document"])
        doc["experiment"] = {"seed": doc.get("experiment", {}).get("seed", 0)}
        doc.pop("monte_carlo", None)
        d["document"] = doc
        text = json.dumps(d, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def child_seed(seed: int, sample: int) -> int:
    """The 63-bit child seed of Monte Carlo sample `sample` (absolute index)."""
    state = np.random.SeedSequence(entropy=seed, spawn_key=(sample,)).generate_state(2, np.uint32)
    return int(state[0]) << 31 ^ int(state[1])


def expand_runs(spec: ExperimentSpec) -> list[RunConfig]:
    """Every run of the experiment, in index order."""
    runs = []
    points = sweep_points(spec)
    n_c, n_s, n_p = len(spec.controllers), spec.monte_carlo.runs, len(points)
    inputs: dict[str, dict] = {}           # per robot name: its files are read once
    for p, point in enumerate(points):
        document = _substituted(spec, point)
        point_spec = _apply_point(spec, point)
        name = point_spec.robot.name
        key = repr((name, point_spec.robot.package_dirs))
        if key not in inputs:
            inputs[key] = run_inputs(name, point_spec.robot.package_dirs)
        presets = {c.preset_file: preset_file_digest(c.preset_file)
                   for c in point_spec.controllers if c.preset_file is not None}
        point_inputs = {**inputs[key], "preset_files": presets} if presets else inputs[key]
        if point_spec.trajectory.file is not None:     # the samples decide the run too
            point_inputs = {**point_inputs, "trajectory_files":
                            trajectory_file_digests(point_spec.trajectory.file)}
        plant_urdf = point_spec.plant.plant_spec(base=spec.source).urdf
        if plant_urdf is not None:
            point_inputs = {**point_inputs, "plant_urdf_digest": plant_urdf_digest(plant_urdf)}
        if point_spec.simulation.theta0_file is not None:     # θ̂(0) decides the run too
            point_inputs = {**point_inputs, "theta0_file_digest": input_file_digest(
                point_spec.simulation.theta0_file, "theta0_file", "θ̂(0) file")}
        for s in range(n_s):
            seed = child_seed(spec.experiment.seed, s)
            for c, ctrl in enumerate(point_spec.controllers):
                # Sample outermost: adding Monte Carlo samples keeps every earlier run's index.
                index = (s * n_p + p) * n_c + c
                runs.append(RunConfig(index=index, run_id=f"{index:05d}-{ctrl.label}",
                                      point_index=p, point=point, sample=s, seed=seed,
                                      label=ctrl.label, controller=ctrl.name,
                                      document=document, inputs=point_inputs))
    return sorted(runs, key=lambda r: r.index)


def sensor_model(section: SensorSection, seed: int) -> SensorModel:
    """The `SensorModel` of a run (its noise seed is the run's child seed)."""
    return SensorModel(sample_rate_hz=section.sample_rate_hz,
                       encoder_counts_per_rev=section.encoder_counts_per_rev,
                       noise_std_rad=section.noise_std_rad, delay_samples=section.delay_samples,
                       seed=seed % 2 ** 32)
