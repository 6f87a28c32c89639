"""One run described by plain values (`RunSpec`), built into robot + controller and simulated.

This is what the CLI's ``oft run`` calls; scripts and experiment files use the same path.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from ..controllers import (
    CONTROLLER_NAMES,
    ControllerSetup,
    build_controller,
    bundled_preset,
    controller_class,
    load_preset_file,
    preset_gains,
)
from ..controllers.base import Controller
from ..controllers.feasibility import check_feasibility
from ..controllers.preset_files import plant_record
from ..controllers.sizing import GainSizing, margin_sized_gains
from ..controllers.stability import ArmPostures, SampledLoop
from ..errors import ConfigError
from ..model.catalog import load_robot
from ..model.engines import engine_named
from ..model.robot import Robot
from ..regressor.base import Regressor
from ..regressor.base_parameters import BaseParameterRegressor
from ..regressor.two_link import TwoLinkRegressor
from ..results.sim_result import SimResult
from ..simulation import PinocchioPlant, SimulationOptions
from ..simulation.engine_run import check_engine, simulate_on
from ..simulation.plant import build_plant
from ..trajectory import (
    HOME_TRAJECTORY_NAME,
    PAPER_TRAJECTORIES,
    DesiredTrajectory,
    home_trajectory,
    paper_trajectory,
)
from .sampled_bounds import (  # noqa: F401
    adaptation_gains_of_model,
    check_sampled_run,
    model_adaptation_postures,
    sampled_stability_factor,
)
from .settings import RUN_SETTINGS, RunSpec, options_settings
from .theta0_file import Theta0File, columns_of, load_theta0_file

log = logging.getLogger(__name__)

CONTROLLERS = CONTROLLER_NAMES
"""Every registered controller can drive `oft run`."""
TWO_LINK = "two_link"
DEFAULT_AMPLITUDE = 0.2
"""Amplitude A (rad) of the default `home` trajectory of an n-joint arm."""


@dataclass
class BuiltRun:
    """A `RunSpec` made concrete."""

    spec: RunSpec
    robot: Robot
    regressor: Regressor
    trajectory: DesiredTrajectory
    controller: Controller
    options: SimulationOptions
    peak_required_torque: np.ndarray
    setup: ControllerSetup
    plant: PinocchioPlant
    postures: ArmPostures | None = None
    """The plant's postures along the trajectory when the sensor is sampled (the sampled
    loop's bound, `sizing.check_sampled_gains`), else None."""


def build_run(spec: RunSpec) -> BuiltRun:
    """Load the robot, check the request (sizes, feasibility), and create the controller.

    The two-link arm uses the closed-form 5-parameter regressor and the presets of
    docs/theory.md §5; any other arm the base-parameter regressor, the ``home`` trajectory
    and margin-sized gains. With a sampled sensor the OFT gains are sized within, and checked
    against, the sampled loop's stability bound (`sizing.check_sampled_gains`) on the plant's
    smallest effective inertia along the trajectory. The returned `BuiltRun.spec` has the
    trajectory name resolved.
    """
    controller_class(spec.controller)                  # an unknown name fails first
    _check_values(spec)
    engine = engine_named(spec.plant.engine)
    if not engine.smooths_coulomb and "smoothing" in spec.plant.friction_coefficients:
        log.warning("the %s plant's Coulomb friction has no smoothing: the Coulomb smoothing "
                    "ε = %s rad/s given for the plant (--coulomb-smoothing, [plant] "
                    "coulomb_smoothing) is not used; leave it out, or use another --plant",
                    engine.name, spec.plant.friction_coefficients["smoothing"])
    robot = load_robot(spec.robot, effort_limit=spec.torque_limit, home=spec.home,
                       package_dirs=tuple(Path(d) for d in spec.package_dirs), lock_joints=spec.lock_joints)
    options = simulation_options(spec, robot.nv)
    plant = build_plant(spec.plant, robot)
    check_engine(spec.plant.engine, plant, options)
    if isinstance(plant, PinocchioPlant):
        plant.check_lag_step(options.effective_dt)
    options.check_memory(robot.nv, 0, 0)       # a lower bound, before the feasibility grid
    name, trajectory = _trajectory(spec, robot)
    if hasattr(trajectory, "fit_summary"):
        log.info("trajectory %s: %s", name, trajectory.fit_summary)
    peak = check_feasibility(robot, trajectory, spec.duration)
    loop = SampledLoop.of(spec.sensor, plant.actuator_time_constant)
    postures = (None if loop is None
                else ArmPostures.along(plant.robot, trajectory, spec.duration))
    regressor, gains, theta = _model(spec, robot, trajectory, peak, loop, postures)
    period = (1.0 / spec.sensor.sample_rate_hz if spec.sensor.sample_rate_hz
              else options.effective_dt)
    file = load_theta0_file(spec.theta0_file, regressor, robot) if spec.theta0_file else None
    theta0 = file.model if file is not None else spec.theta0_scale * theta
    setup = ControllerSetup(regressor, trajectory, gains, theta0, period)
    if spec.adapt_friction:
        setup = friction_setup(setup, spec, robot, peak, file)
    elif file is not None and file.friction:
        log.warning("θ̂(0) file %s: its %d friction entries are not used: they start the "
                    "friction columns of --adapt-friction (e.g. %s), which this run has not",
                    spec.theta0_file, len(file.friction), columns_of(file))
    controller = build_controller(spec.controller, setup, spec.gains)
    warn_broken_conditions(getattr(controller, "gains", None), spec)
    built = BuiltRun(replace(spec, trajectory=name), robot, regressor, trajectory, controller,
                     options, peak, setup, plant, postures)
    check_sampled_run(built, controller, _gain_source(spec, robot),
                      sized=not spec.gains and spec.preset_file is None and not _is_two_link(robot))
    return built


def simulation_options(spec: RunSpec, num_joints: int) -> SimulationOptions:
    """The `SimulationOptions` of a run, checked for `num_joints`: the settings marked
    ``options`` in the table (`settings.RUN_SETTINGS`). The one place options are made from a
    spec: `build_run` and the experiments' early checks call it."""
    values = {s.name: getattr(spec, s.name) for s in options_settings()}
    return SimulationOptions(**values).validated(num_joints)


def _gain_source(spec: RunSpec, robot: Robot) -> str:
    """Where a run's OFT gains come from, for messages."""
    if spec.gains:
        return f"the gains given ({', '.join(sorted(spec.gains))}: --gain or gains.<name>)"
    if spec.preset_file is not None:
        return f"the gains of preset file {spec.preset_file}"
    if _is_two_link(robot):
        return f"the gains of preset {spec.preset!r}"
    return "the margin-sized gains"


def _check_values(spec: RunSpec) -> None:
    if not np.isfinite(spec.theta0_scale) or spec.theta0_scale < 0:
        raise ConfigError(f"theta0_scale = {spec.theta0_scale!r} must be a finite number ≥ 0")
    for field_name in ("q0_offset", "home", "torque_limit"):
        value = getattr(spec, field_name)
        if isinstance(value, dict):
            value = list(value.values())
        if value is not None and not np.all(np.isfinite(np.asarray(value, dtype=float))):
            raise ConfigError(f"{field_name} = {list(value)} must hold finite numbers")


def _is_two_link(robot: Robot) -> bool:
    """The paper's arm: the bundled two-link URDF with both joints (a locked joint makes it
    another arm: base parameters, the home trajectory, margin-sized gains)."""
    return robot.name == TWO_LINK and robot.source == "bundled" and not robot.locked_joints


def is_trajectory_file(name: str | None) -> bool:
    """True when a `RunSpec.trajectory` names a trajectory file rather than a trajectory."""
    return name is not None and (Path(name).suffix.lower() in (".csv", ".toml")
                                 or "/" in name or "\\" in name)


def _trajectory(spec: RunSpec, robot: Robot) -> tuple[str, DesiredTrajectory]:
    """The trajectory's resolved name and the trajectory (T1 on the two-link arm, else home;
    a user's file or waypoints fitted and checked against the position and velocity limits)."""
    from ..trajectory_file import check_limits, fit_spline, load_trajectory_file, waypoint_samples

    two_link = _is_two_link(robot)
    trajectory: Any        # a SplineTrajectory or a MultiSineTrajectory (a DesiredTrajectory)
    name = spec.trajectory or ("T1" if two_link else HOME_TRAJECTORY_NAME)
    if spec.waypoints is not None and spec.trajectory is not None:
        raise ConfigError(f"give a trajectory ({spec.trajectory!r}) or waypoints, not both")
    if spec.smoothing is not None and spec.waypoints is None \
            and not is_trajectory_file(spec.trajectory):
        raise ConfigError(f"smoothing applies to a trajectory file or waypoints only (got "
                          f"trajectory {name!r})")
    if spec.waypoints is not None:
        name = "waypoints"
        t, q = waypoint_samples(list(spec.waypoints), robot.nv, "trajectory")
        trajectory = fit_spline(t, q, robot.joint_names, spec.smoothing or 0.0)
    elif is_trajectory_file(spec.trajectory):
        trajectory = load_trajectory_file(spec.trajectory, robot.joint_names,
                                          smoothing=spec.smoothing)
    elif name == HOME_TRAJECTORY_NAME:
        lower, upper = robot.position_limits
        trajectory = home_trajectory(robot.home_posture(), lower, upper,
                                     amplitude=DEFAULT_AMPLITUDE if spec.amplitude is None
                                     else spec.amplitude, joint_names=robot.joint_names,
                                     requested=spec.amplitude is not None
                                     or spec.home is not None)
    elif name in PAPER_TRAJECTORIES and two_link:
        trajectory = paper_trajectory(name)
    else:
        valid = sorted(PAPER_TRAJECTORIES) + [HOME_TRAJECTORY_NAME] if two_link \
            else [HOME_TRAJECTORY_NAME]
        raise ConfigError(f"trajectory {name!r} is not available on {robot.name}; valid: "
                          f"{valid} or a trajectory file (.csv, .toml)", value=name,
                          valid=valid)
    if hasattr(trajectory, "fit_summary"):
        check_limits(trajectory, *robot.position_limits, robot.model.velocityLimit,
                     spec.duration)
    for field_name in ("amplitude", "home"):
        if getattr(spec, field_name) is not None and name != HOME_TRAJECTORY_NAME:
            raise ConfigError(f"{field_name} applies to the 'home' trajectory only "
                              f"(got trajectory {name!r})")
    return name, trajectory


def controller_regressor(robot: Robot) -> Regressor:
    """The regressor `build_run` gives the controller: closed form on the bundled two-link
    arm, base parameters (`BaseParameterRegressor`) on any other."""
    return TwoLinkRegressor() if _is_two_link(robot) else BaseParameterRegressor(robot)


def _model(spec: RunSpec, robot: Robot, trajectory, peak, loop: SampledLoop | None = None,
           postures: ArmPostures | None = None):
    """(regressor, OFT gains, nominal θ): closed form and presets on the two-link arm,
    base parameters and margin-sized gains on any other (within the sampled-data bound along
    the plant's `postures` when `loop` is sampled); a preset file replaces the gains."""
    if spec.sizing_omega is not None:
        problem = RUN_SETTINGS["sizing_omega"].problem(spec.sizing_omega)
        given = ("the two-link arm's gains are its presets'" if _is_two_link(robot)
                 else "a preset file gives the gains" if spec.preset_file is not None else None)
        if problem or given:
            raise ConfigError(f"sizing_omega = {spec.sizing_omega!r} rad/s: "
                              + (problem or f"it sizes the margin-sized gains, and {given}; "
                                            f"leave sizing_omega (--sizing-omega) out, or "
                                            f"change gains by name (--gain, gains.<name>)"),
                              value=spec.sizing_omega)
    if _is_two_link(robot):
        regressor: Regressor = controller_regressor(robot)
        gains = None
        if spec.preset_file is None:
            preset = bundled_preset(spec.preset)
            gains = preset_gains(preset)
            check_preset_sizes(preset, gains, robot, regressor,
                               friction=bool(spec.adapt_friction))
    else:
        if spec.preset != "recommended":
            raise ConfigError(f"preset {spec.preset!r} is for the two-link arm; on {robot.name} "
                              f"the gains are sized from the torque margin: use 'recommended' "
                              f"or a preset file")
        regressor = controller_regressor(robot)
        gains = None
    theta = regressor.true_parameters(robot)
    if spec.preset_file is not None:
        gains = preset_file_gains(spec, robot, regressor)
    elif gains is None:
        inertia = np.diag(robot.mass_matrix(trajectory.offset))
        if postures is not None:       # Γ sized within the adaptive loop's bound as well
            postures = postures.with_regressor(regressor, trajectory)
        sizing = (GainSizing() if spec.sizing_omega is None
                  else GainSizing(omega=spec.sizing_omega))
        gains = margin_sized_gains(robot.effort_limit, peak, inertia, theta, sizing,
                                   loop=loop, postures=postures)
    return regressor, gains, theta


def warn_broken_conditions(gains, spec: RunSpec) -> None:
    """Log a warning when the OFT gains break ξ < A/B (docs/theory.md §4), naming the bound:
    given by hand (``--gain``) or by a preset, before simulating."""
    check = getattr(gains, "broken_conditions", None)
    if check is None:
        return
    source = (f"preset file {spec.preset_file}" if spec.preset_file
              else f"preset {spec.preset}") + (" with --gain overrides" if spec.gains else "")
    for line in check():
        log.warning("gains (%s): %s", source, line)


def preset_context(spec: RunSpec, robot: Robot) -> dict:
    """What a run is, as a preset's ``[tuned_for]`` records it (`PresetFile.mismatches`)."""
    sensor = {k: v for k, v in spec.sensor.to_dict().items() if v is not None and k != "seed"}
    return {"robot": spec.robot, "trajectory": spec.trajectory or (
        "T1" if _is_two_link(robot) else HOME_TRAJECTORY_NAME),
        "torque_limit": robot.effort_limit.tolist(), "theta0_scale": spec.theta0_scale,
        "sensor": sensor, "adapt_friction": spec.adapt_friction,
        "plant": plant_record(spec.plant.to_dict())}


def preset_file_gains(spec: RunSpec, robot: Robot, regressor: Regressor):
    """The OFT gains of `spec.preset_file`; warns (log) when it was tuned for another task."""
    preset = load_preset_file(resolve_path(str(spec.preset_file)))
    gains = preset_gains(preset)
    check_preset_sizes(preset, gains, robot, regressor, friction=bool(spec.adapt_friction))
    for line in preset.mismatches(preset_context(spec, robot)):
        log.warning("preset %s: %s", preset.path, line)
    if preset.extra.get("settled") is False:
        log.warning("preset %s: written by oft tune --write-unsettled (its search found no "
                    "candidate that settled on every member)", preset.path)
    return gains


def check_preset_sizes(preset, gains, robot: Robot, regressor: Regressor,
                       friction: bool = False) -> None:
    """Refuse a preset whose per-joint gains do not fit `robot` (another arm's preset), or
    whose Γ has neither one value nor one per parameter of `regressor` (the model's; with
    `friction`, more values are the friction columns', which come after the model's)."""
    where = str(preset.path or preset.name)
    tuned = preset.tuned_for.get("robot")
    of = f" (tuned for {tuned!r})" if tuned else ""
    n, p = robot.nv, regressor.num_parameters
    for name, size in type(gains).field_sizes().items():
        count = np.atleast_1d(np.asarray(getattr(gains, name))).size
        if size == "joint" and count not in (1, n):
            raise ConfigError(f"gains.{name} has {count} values but {robot.name} has {n} "
                              f"joints: this preset is for another robot{of}",
                              where=where, value=count, valid=n)
        if size == "parameter" and count != 1 and count < p:
            raise ConfigError(f"gains.{name} has {count} values but the regressor of "
                              f"{robot.name} has {p} parameters: this preset is for another "
                              f"robot{of}", where=where, value=count, valid=p)
        if size == "parameter" and count > p and not friction:
            terms = preset.tuned_for.get("adapt_friction")
            raise ConfigError(f"gains.{name} has {count} values but the regressor of "
                              f"{robot.name} has {p} parameters: the preset adapts friction "
                              f"columns ({terms!r}); run with adapt_friction "
                              f"(--adapt-friction {terms or 'TERMS'})", where=where,
                              value=count, valid=p)


def resolve_path(path: str) -> Path:
    """A user path as given (relative to the current folder)."""
    return Path(path)


def friction_setup(setup: ControllerSetup, spec: RunSpec, robot: Robot, peak,
                   theta0_file: Theta0File | None = None) -> ControllerSetup:
    """The setup with friction columns appended to the regressor: Γ_f sized from the torque
    margins (`controllers.sizing.friction_adaptation_gains`), θ̂_f(0) = 0 (docs/theory.md §7)
    or, for the entries a θ̂(0) file gives, the file's (``oft identify`` writes them)."""
    from ..controllers.sizing import friction_adaptation_gains
    from ..regressor.friction import FRICTION_COLUMNS, FrictionAwareRegressor, friction_column_peaks

    terms = [t.strip() for t in (spec.adapt_friction or "").split("+")]
    unknown = [t for t in terms if t not in FRICTION_COLUMNS]
    if unknown or not terms:
        raise ConfigError(f"adapt_friction = {spec.adapt_friction!r}: unknown term(s) "
                          f"{unknown}; valid terms {list(FRICTION_COLUMNS)} joined by '+'",
                          value=spec.adapt_friction, valid=list(FRICTION_COLUMNS))
    reg = FrictionAwareRegressor(setup.regressor, coulomb_smoothing=spec.coulomb_smoothing,
                                 **{column: column in terms for column in FRICTION_COLUMNS})
    gains = setup.oft_gains
    gamma = np.atleast_1d(np.asarray(gains.adaptation_gain, float))
    p = setup.regressor.num_parameters
    if gamma.size not in (1, p, reg.num_parameters):
        raise ConfigError(f"adaptation_gain has {gamma.size} values; with adapt_friction = "
                          f"{spec.adapt_friction!r} it takes 1, {p} (the model's) or "
                          f"{reg.num_parameters} (model and friction columns)",
                          value=gamma.size, valid=[1, p, reg.num_parameters])
    if gamma.size != reg.num_parameters:          # a preset may carry its Γ_f already
        peaks = friction_column_peaks(reg, setup.trajectory, spec.duration)
        gamma_f = friction_adaptation_gains(robot.effort_limit, peak, peaks)
        gamma = np.concatenate([np.broadcast_to(gamma, (p,)), gamma_f])
    gains = gains.with_values(adaptation_gain=gamma)
    given = {} if theta0_file is None else theta0_file.friction
    names = reg.parameter_names[setup.regressor.num_parameters:]
    theta = np.concatenate([setup.theta_model, [given.get(name, 0.0) for name in names]])
    if theta0_file is not None and given:
        used = [name for name in names if name in given]
        log.info("θ̂_f(0) from %s: %d of the %d friction entries (the others start at 0)",
                 spec.theta0_file, len(used), len(names))
        eps = theta0_file.coulomb_smoothing
        if (eps is not None and set(used) & set(reg.coulomb_names)
                and not np.isclose(eps, reg.coulomb_smoothing)):
            log.warning("the θ̂(0) file's Coulomb entries are for tanh(q̇/ε) with ε = %g rad/s, "
                        "the controller's Coulomb columns use ε = %g rad/s: set "
                        "coulomb_smoothing = %g ([[controllers]] coulomb_smoothing of an "
                        "experiment file, or RunSpec; oft run's --coulomb-smoothing is the "
                        "plant's) to start from the identified model", eps,
                        reg.coulomb_smoothing, eps)
    return ControllerSetup(reg, setup.trajectory, gains, theta, setup.sample_period)


def run(spec: RunSpec) -> SimResult:
    """Build and simulate one run; the spec is stored in the result's configuration."""
    return simulate_built(build_run(spec))


def simulate_built(built: BuiltRun, on_step=None) -> SimResult:
    """Simulate a run made by `build_run` (on its plant's engine, `model.engines`);
    `on_step(t, q)` observes it as it advances (see `simulation.simulate`)."""
    config = {"run_spec": built.spec.to_dict(),
              "peak_required_torque_Nm": built.peak_required_torque.tolist(),
              "trajectory": built.trajectory.to_dict()}
    return simulate_on(built.plant, built.controller, built.options,
                       engine=built.spec.plant.engine, config=config, on_step=on_step)


def fresh_result_dir(root: Path, label: str) -> Path:
    """A new folder name under `root`: ``<label>-YYYYmmdd-HHMMSS`` (+ ``-2``… if taken)."""
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path(root) / f"{label}-{stamp}"
    path, k = base, 1
    while path.exists():
        k += 1
        path = base.with_name(f"{base.name}-{k}")
    return path
