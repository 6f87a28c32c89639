"""Experiment files (TOML) read into typed dataclasses, expanded into runs, and runs built.

An experiment is one robot and trajectory, a list of controllers, a sensor model, a model
perturbation, and optionally a sweep grid and/or a Monte Carlo count::

    [experiment]                     name, description, seed, output, workers
    [robot]                          name, torque_limit
    [trajectory]                     name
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
from ..controllers.preset_files import read_toml
from ..errors import ConfigError
from .inputs import preset_file_digest, resolve_robot_name, run_inputs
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
    """``[robot]``: a loadable robot name or URDF path; torque limits τ_max per joint, N·m."""

    name: str = _f("str", "two_link")
    torque_limit: tuple[float, ...] | None = _f("floats")


@dataclass(frozen=True)
class TrajectorySection:
    """``[trajectory]``: the desired trajectory's name (None: the robot's default)."""

    name: str | None = _f("str")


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


@dataclass(frozen=True)
class PlantSection:
    """``[plant]``: what the arm really is (docs/theory.md §7; `plant_spec.PlantSpec`).

    engine (``pinocchio`` | ``mujoco``); friction: a preset (``cicese_two_link``,
    ``panda_sigmoid``) or ``urdf``; or friction_model (terms joined by ``+``) with the
    coefficients viscous (N·m·s/rad), coulomb (N·m), static (N·m), stribeck_velocity (rad/s),
    coulomb_smoothing (ε, rad/s), sigmoid_amplitude, sigmoid_slope, sigmoid_offset (one value
    or one per joint); armature (kg·m² per joint); actuator_time_constant (s per joint); urdf
    (a plant URDF with the model's joints, relative to the experiment file).
    """

    engine: str = _f("str", "pinocchio")
    friction: str | None = _f("str")
    friction_model: str | None = _f("str")
    viscous: list | float | None = _f("number_or_floats")
    coulomb: list | float | None = _f("number_or_floats")
    static: list | float | None = _f("number_or_floats")
    stribeck_velocity: list | float | None = _f("number_or_floats")
    coulomb_smoothing: float | None = _f("float")
    sigmoid_amplitude: list | float | None = _f("number_or_floats")
    sigmoid_slope: list | float | None = _f("number_or_floats")
    sigmoid_offset: list | float | None = _f("number_or_floats")
    armature: list | float | None = _f("number_or_floats")
    actuator_time_constant: list | float | None = _f("number_or_floats")
    urdf: str | None = _f("str")

    def plant_spec(self, n: int | None = None, base: str | None = None):
        """The `PlantSpec` of this section (a relative URDF resolved against `base`)."""
        from ..model.plant_spec import PlantSpec

        coeff_names = ("viscous", "coulomb", "static", "stribeck_velocity", "sigmoid_amplitude",
                       "sigmoid_slope", "sigmoid_offset")
        coefficients = {k: getattr(self, k) for k in coeff_names if getattr(self, k) is not None}
        if self.coulomb_smoothing is not None:
            coefficients["smoothing"] = self.coulomb_smoothing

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
              "table": "a table"}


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
    if e.seed < 0:
        raise ConfigError(f"{src}: experiment.seed = {e.seed}: expected a whole number ≥ 0")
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
            options.check_memory(1, 1, 1)
        except ConfigError as exc:
            raise exc.located(f"{src}: simulation") from None


def load_experiment(path: str | Path) -> ExperimentSpec:
    """Read and check an experiment file (TOML)."""
    path = Path(path)
    data = read_toml(path, "experiment file")
    _resolve_robot_paths(data, path.parent)
    _resolve_preset_paths(data, path.parent)
    return parse_experiment(data, str(path))


def _resolve_preset_paths(data: dict, base: Path) -> None:
    """Make relative ``[[controllers]] preset_file`` paths relative to `base` (the file's
    folder)."""
    for table in data.get("controllers") or []:
        if isinstance(table, dict) and isinstance(table.get("preset_file"), str):
            path = Path(table["preset_file"]).expanduser()
            table["preset_file"] = str(path if path.is_absolute() else (base / path).resolve())


def _resolve_robot_paths(data: dict, base: Path) -> None:
    """Make relative URDF paths in ``[robot] name`` (and its sweep) relative to `base`."""
    robot = data.get("robot")
    if isinstance(robot, dict) and isinstance(robot.get("name"), str):
        robot["name"] = resolve_robot_name(robot["name"], base)
    sweep = data.get("sweep")
    if isinstance(sweep, dict) and isinstance(sweep.get("robot.name"), list):
        sweep["robot.name"] = [resolve_robot_name(v, base) if isinstance(v, str) else v
                               for v in sweep["robot.name"]]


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
        if name not in inputs:
            inputs[name] = run_inputs(name)
        presets = {c.preset_file: preset_file_digest(c.preset_file)
                   for c in point_spec.controllers if c.preset_file is not None}
        point_inputs = {**inputs[name], "preset_files": presets} if presets else inputs[name]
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
