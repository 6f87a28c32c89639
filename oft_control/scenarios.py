"""One run described by plain values (`RunSpec`), built into robot + controller and simulated.

This is what the CLI's ``oft run`` calls; scripts and experiment files use the same path.
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass
from datetime import datetime
from pathlib import Path

import numpy as np

from .controllers import AdaptiveOFT, FixedModelOFT, two_link_preset
from .controllers.base import Controller
from .errors import ConfigError
from .feasibility import check_feasibility
from .regressor import BaseParameterRegressor, Regressor, TwoLinkRegressor
from .results import SimResult
from .robot import Robot, load_robot
from .simulation import SimulationOptions, simulate
from .trajectory import MultiSineTrajectory, paper_trajectory

log = logging.getLogger(__name__)

CONTROLLERS = ("adaptive_oft", "oft_fixed_model")


@dataclass(frozen=True)
class RunSpec:
    """Everything that defines one run.

    Attributes:
        robot: bundled name, example-robot-data name or URDF path.
        trajectory: ``T1``/``T2``/``T3`` (two-link arm).
        preset: gain preset (``recommended`` or ``seed``).
        controller: ``adaptive_oft`` or ``oft_fixed_model``.
        theta0_scale: θ̂(0) = scale · θ (0 allowed); for the fixed model, its θ = scale · θ.
        q0_offset: q(0) − q_d(0), rad, per joint (None: start on the trajectory).
        duration: simulated time, s.
        dt: RK4 step, s.
        torque_limit: τ_max per joint, N·m (None: the URDF's effort limits).
    """

    robot: str = "two_link"
    trajectory: str = "T1"
    preset: str = "recommended"
    controller: str = "adaptive_oft"
    theta0_scale: float = 0.8
    q0_offset: tuple[float, ...] | None = None
    duration: float = 20.0
    dt: float = 1e-3
    torque_limit: tuple[float, ...] | None = None

    def to_dict(self) -> dict:
        """JSON-ready copy."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


@dataclass
class BuiltRun:
    """A `RunSpec` made concrete."""

    spec: RunSpec
    robot: Robot
    regressor: Regressor
    trajectory: MultiSineTrajectory
    controller: Controller
    options: SimulationOptions
    peak_required_torque: np.ndarray


def build_run(spec: RunSpec) -> BuiltRun:
    """Load the robot, check the request (sizes, feasibility), and create the controller."""
    if spec.controller not in CONTROLLERS:
        raise ConfigError(f"unknown controller {spec.controller!r}; valid: {list(CONTROLLERS)}")
    if not np.isfinite(spec.theta0_scale) or spec.theta0_scale < 0:
        raise ConfigError(f"theta0_scale = {spec.theta0_scale!r} must be a finite number ≥ 0")
    robot = load_robot(spec.robot)
    if spec.torque_limit is not None:
        robot = robot.with_effort_limit(spec.torque_limit)
    options = SimulationOptions(duration=spec.duration, dt=spec.dt,
                                q0_offset=spec.q0_offset).validated(robot.nv)
    if robot.name != "two_link":
        raise ConfigError(f"robot {robot.name!r}: only the two-link arm has gain presets so far")
    regressor = TwoLinkRegressor()
    trajectory = paper_trajectory(spec.trajectory)
    gains = two_link_preset(spec.preset)
    peak = check_feasibility(robot, trajectory, spec.duration)
    theta = regressor.true_parameters(robot)
    if spec.controller == "adaptive_oft":
        controller: Controller = AdaptiveOFT(regressor, trajectory, gains, spec.theta0_scale * theta)
    else:
        controller = FixedModelOFT(regressor, trajectory, gains, spec.theta0_scale * theta)
    return BuiltRun(spec, robot, regressor, trajectory, controller, options, peak)


def run(spec: RunSpec) -> SimResult:
    """Build and simulate one run; the spec is stored in the result's configuration."""
    built = build_run(spec)
    return simulate(built.robot, built.controller, built.options, built.regressor,
                    config={"run_spec": spec.to_dict(),
                            "peak_required_torque_Nm": built.peak_required_torque.tolist()})


def fresh_result_dir(root: Path, label: str) -> Path:
    """A new folder name under `root`: ``<label>-YYYYmmdd-HHMMSS`` (+ ``-2``… if taken)."""
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path(root) / f"{label}-{stamp}"
    path, k = base, 1
    while path.exists():
        k += 1
        path = base.with_name(f"{base.name}-{k}")
    return path
