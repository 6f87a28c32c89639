"""Experiment runs made concrete: the plant (with its perturbation), the controller with its
gains, and the simulation options of one `RunConfig` (see `experiments.spec`).

θ̂(0), fixed models and gravity feedforwards are ``model_scale · θ_nominal`` (default
``simulation.theta0_scale``), where θ_nominal are the parameters of the robot *as loaded*; the
plant is that robot with the perturbation applied (so a payload is unknown to every model).
Baseline gains default to the OFT gains' small-error equivalents (`baseline_gains`).
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..controllers import build_controller
from ..controllers.base import Controller
from ..controllers.feasibility import check_feasibility
from ..controllers.sampled import DiscreteStateController
from ..errors import ConfigError, OftError
from ..model.engines import DEFAULT_ENGINE, engine_named
from ..model.robot import Robot
from ..model.variants import perturbed_plant
from ..regressor.base import Regressor
from ..simulation import PinocchioPlant, SimulationOptions
from ..simulation.engine_run import check_engine
from .run_spec import RunSpec, build_run, check_sampled_run
from .spec import (
    GAIN_SIZES,
    ExperimentSpec,
    RunConfig,
    parse_experiment,
    run_spec_values,
    sensor_model,
)

log = logging.getLogger(__name__)


@dataclass
class ExperimentRun:
    """A run made concrete: plant, controller, options (what `simulate` takes)."""

    config: RunConfig
    plant: PinocchioPlant
    nominal: Robot
    regressor: Regressor
    controller: Controller
    options: SimulationOptions
    info: dict
    engine: str = DEFAULT_ENGINE


def _arrays(values: dict) -> dict:
    """TOML gain values with lists as arrays."""
    return {k: (np.asarray(v, float) if isinstance(v, list) else v) for k, v in values.items()}


def build_experiment_run(run: RunConfig, source: str = "<experiment>",
                         shared: dict | None = None) -> ExperimentRun:
    """Load the robot, perturb the plant, build the controller and the options of one run.

    `shared` (validation only) keeps the robot, trajectory and feasibility check of each
    distinct `RunSpec` across calls: what is common to many runs is checked once."""
    spec = parse_experiment(run.document, source)
    position = [c.label for c in spec.controllers].index(run.label)
    ctrl = spec.controllers[position]
    where = f"{source}: controllers[{position}]"
    sim = spec.simulation
    try:
        run_spec = RunSpec(**run_spec_values(spec, ctrl, source))
        if shared is None:
            built = build_run(run_spec)
        else:
            key = repr(run_spec)
            if key not in shared:
                if len(shared) >= 64:      # bounded: a grid over RunSpec fields shares nothing
                    shared.clear()
                shared[key] = build_run(run_spec)
            built = shared[key]
    except OftError as exc:
        raise exc.located(source) from None
    nominal, regressor, trajectory = built.robot, built.setup.regressor, built.trajectory
    n, p = nominal.nv, regressor.num_parameters
    for group in ("gains",):
        for key, value in getattr(ctrl, group).items():
            size = GAIN_SIZES[ctrl.name][key]
            want = {"joint": n, "parameter": p, "scalar": 1}[size]
            if isinstance(value, list) and len(value) != want:
                raise ConfigError(f"{where}.gains.{key} = {value}: expected {want} values "
                                  f"(one per {size}; {nominal.name} has {n} joints and the "
                                  f"regressor {p} parameters) or a single number")
    rng = np.random.default_rng(run.seed)
    pert = spec.perturbation
    body, info = perturbed_plant(built.plant.robot, pert.payload_mass_kg, pert.payload_com_m,
                                 pert.parameter_error_pct, rng)
    if pert.parameter_error_pct > 0 or pert.payload_mass_kg > 0:
        refusal = engine_named(run_spec.plant.engine).refusal(body_changed=True)
        if refusal:
            raise ConfigError(f"{source}: {refusal}")
        try:
            check_feasibility(body, trajectory, sim.duration)
        except OftError as exc:
            raise exc.located(f"{source}: perturbed plant") from None
    plant = PinocchioPlant(body, built.plant.friction, built.plant.actuator_time_constant)
    theta_nominal = regressor.true_parameters(nominal)
    scale = sim.theta0_scale if ctrl.model_scale is None else ctrl.model_scale
    from_file = sim.theta0_file is not None and ctrl.model_scale is None
    theta_model = (np.array(built.setup.theta_model, float) if from_file
                   else scale * theta_nominal)
    sensor = sensor_model(spec.sensor, run.seed)
    period = 1.0 / sensor.sample_rate_hz if sensor.sample_rate_hz else built.options.dt
    if ctrl.adapt_friction and not from_file:   # θ̂_f(0) = 0 whatever the scale (theory §7);
        theta_model[built.regressor.num_parameters:] = 0.0   # a θ̂(0) file gives its own
    setup = dataclasses.replace(built.setup, theta_model=theta_model, sample_period=period)
    try:
        controller = build_controller(ctrl.name, setup, _arrays(ctrl.gains), ctrl.gain_scale)
    except ConfigError as exc:
        raise (exc if str(exc).startswith(source) else exc.located(where)) from None
    if ctrl.gains or ctrl.gain_scale:           # build_run checked the gains it made
        try:
            check_sampled_run(built, controller, f"the gains of {ctrl.label or ctrl.name}")
        except ConfigError as exc:
            raise exc.located(where) from None
    if isinstance(controller, DiscreteStateController) and sensor.is_continuous:
        log.info("%s runs in continuous time: its finite difference becomes the dirty "
                 "derivative with time constant %g s", ctrl.name, period)
    options = dataclasses.replace(built.options, sensor=sensor)     # the run's own noise seed
    try:
        options.check_memory(n, controller.state_size, p)
    except ConfigError as exc:
        raise exc.located(f"{source}: simulation") from None
    try:
        check_engine(spec.plant.engine, plant, options)
    except ConfigError as exc:
        raise exc.located(f"{source}: plant") from None
    info.update(theta_nominal=theta_nominal.tolist(), model_scale=scale,
                sensor=sensor.to_dict(), sample_period_s=period,
                peak_required_torque_Nm=built.peak_required_torque.tolist())
    info.update(plant=spec.plant.plant_spec(base=source).to_dict())
    return ExperimentRun(run, plant, nominal, regressor, controller, options, info,
                         engine=spec.plant.engine)


def validate_runs(spec: ExperimentSpec, runs: list[RunConfig]) -> None:
    """Build one run of every (grid point, controller) among `runs`, and one of every Monte
    Carlo sample when parameters are perturbed (each draw must stay physical and feasible):
    every error surfaces before any run starts."""
    built_keys: set[tuple[int, str]] = set()
    built_samples: set[tuple[int, int]] = set()
    shared: dict[str, Any] = {}
    for run in runs:
        key, sample = (run.point_index, run.label), (run.point_index, run.sample)
        perturbed = spec.perturbation.parameter_error_pct > 0
        if key in built_keys and (not perturbed or sample in built_samples):
            continue
        build_experiment_run(run, spec.source, shared)
        built_keys.add(key)
        built_samples.add(sample)
