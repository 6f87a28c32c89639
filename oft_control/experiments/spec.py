"""Experiment files (TOML) read into typed dataclasses, expanded into runs, and runs built.

An experiment is one robot and trajectory, a list of controllers, a sensor model, a model
perturbation, and optionally a sweep grid and/or a Monte Carlo count::

    [experiment]                     name, description, seed, output, workers
    [robot]                          name, torque_limit, package_dirs, lock_joints
    [trajectory]                     name | file (.csv/.toml) | [[trajectory.waypoints]] t, q;
                                     smoothing; home, amplitude (of the home trajectory)
    [simulation]                     duration, dt, q0_offset, theta0_scale, theta0_file, error_bound,
                                     log_every, backend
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
The typed sections live in `experiments.sections` (the run settings' keys made from
`settings.RUN_SETTINGS`), the runs in `experiments.expansion`; their names are importable
from here.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import logging
import math
from pathlib import Path
from typing import Any

from ..controllers import CONTROLLER_CLASSES
from ..errors import MAX_SEED, ConfigError
from ..toml_input import is_finite_number, read_toml
from .expansion import RunConfig, child_seed, expand_runs
from .inputs import resolve_relative_paths

# The typed sections and the runs (public import path: experiments.spec).
from .sections import (
    FOLDER_NAME,
    GAIN_SIZES,
    MAX_LABEL_CHARS,
    MAX_RUNS,
    SECTIONS,
    ControllerSection,
    ExperimentSection,
    ExperimentSpec,
    MonteCarloSection,
    PerturbationSection,
    PlantSection,
    RobotSection,
    SensorSection,
    SimulationSection,
    TrajectorySection,
    _convert,
    _section,
    run_spec_values,
    sensor_model,
)

__all__ = ["ControllerSection", "ExperimentSection", "ExperimentSpec", "GAIN_SIZES",
           "MAX_LABEL_CHARS", "MAX_RUNS", "MonteCarloSection", "PerturbationSection",
           "PlantSection", "RobotSection", "RunConfig", "SECTIONS", "SensorSection",
           "SimulationSection", "TrajectorySection", "child_seed", "count_runs",
           "expand_runs", "load_experiment", "parse_experiment", "run_spec_values",
           "sensor_model", "sweep_points"]

log = logging.getLogger(__name__)

_OFT_NAMES = ("adaptive_oft", "oft_fixed_model")


def _controller_section(table, where: str) -> Any:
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
    if not FOLDER_NAME.fullmatch(label) or len(label) > MAX_LABEL_CHARS:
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
    if not FOLDER_NAME.fullmatch(e.name) or len(e.name) > MAX_LABEL_CHARS:
        raise ConfigError(f"{src}: experiment.name = {e.name!r}: expected a plain folder name of "
                          f"at most {MAX_LABEL_CHARS} letters, digits, '_', '.', '-' (it names "
                          f"the folder results/<name>; use [experiment] output for a path)")
    if e.workers < 1:
        raise ConfigError(f"{src}: experiment.workers = {e.workers}: expected a whole number ≥ 1")
    if m.runs < 1:
        raise ConfigError(f"{src}: monte_carlo.runs = {m.runs}: expected a whole number ≥ 1")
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
        from .run_spec import simulation_options
        from .settings import RunSpec

        values = run_spec_values(spec, spec.controllers[0], src)
        values.update(q0_offset=None, dt=min(s.dt, s.duration))    # sizes: checked per run
        try:    # steps, sample period, memory
            simulation_options(RunSpec(**values), 1).check_memory(1, 1, 1)
        except ConfigError as exc:
            raise exc.located(f"{src}: simulation") from None


def _check_trajectory(section: Any, where: str) -> None:
    """One of name, file and waypoints; waypoints shaped {t = number, q = [numbers]};
    smoothing only with a file or waypoints, home and amplitude only with the home trajectory
    (their bounds are the settings table's, checked when the section is read)."""
    given = [k for k in ("name", "file", "waypoints") if getattr(section, k) is not None]
    name = section.name or ""
    if name.lower().endswith((".csv", ".toml")) or "/" in name or "\\" in name:
        raise ConfigError(f"{where}.name = {name!r}: a trajectory file is given as file = "
                          f"{name!r} (relative to the experiment file)")
    if len(given) > 1:
        raise ConfigError(f"{where}: give one of name, file and waypoints; got {given}")
    for i, w in enumerate(section.waypoints or ()):
        t, q = w.get("t"), w.get("q")
        if set(w) != {"t", "q"} or not is_finite_number(t) \
                or not isinstance(q, list) or not q \
                or not all(is_finite_number(x) for x in q):
            raise ConfigError(f"{where}.waypoints[{i}] = {w!r}: expected t = a number (s) and "
                              f"q = a list of numbers (rad, one per joint)")
    if section.smoothing is not None and not (section.file or section.waypoints):
        raise ConfigError(f"{where}.smoothing: applies to a file or waypoints only")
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

