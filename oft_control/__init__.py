"""oft_control: adaptive output-feedback tracking control of robot arms with bounded torques.

Flat public API; see README.md. Units: rad, rad/s, N·m, s.
"""

from .controllers import (AdaptiveOFT, Controller, FixedModelOFT, OFTGains, OracleController,
                          ReferenceSample, two_link_preset)
from .errors import (ConfigError, InfeasibleTrajectoryError, OftError, ResultError,
                     RobotLoadError)
from .feasibility import check_feasibility, required_torque
from .regressor import BaseParameterRegressor, Regressor, TwoLinkRegressor
from .results import SimResult, compute_metrics, load_result, save_result
from .robot import Robot, load_robot
from .scenarios import RunSpec, build_run, run
from .simulation import SimulationOptions, simulate
from .trajectory import MultiSineTrajectory, TrajectorySample, paper_trajectory

__version__ = "0.1.0"

__all__ = [
    "AdaptiveOFT", "Controller", "FixedModelOFT", "OFTGains", "OracleController",
    "ReferenceSample", "two_link_preset", "ConfigError", "InfeasibleTrajectoryError", "OftError",
    "ResultError", "RobotLoadError", "check_feasibility", "required_torque",
    "BaseParameterRegressor", "Regressor", "TwoLinkRegressor", "SimResult", "compute_metrics",
    "load_result", "save_result", "Robot", "load_robot", "RunSpec", "build_run", "run",
    "SimulationOptions", "simulate", "MultiSineTrajectory", "TrajectorySample",
    "paper_trajectory", "__version__",
]

# Baselines (MATH.md §6) and experiment files.
from .controllers import (CONTROLLER_CLASSES, ComputedTorqueOracle,  # noqa: E402
                          LinearFilterAdaptiveOFB, PDFiniteDifference, PDFiniteDifferenceGravity,
                          SlotineLiOracle)
from .experiment_spec import load_experiment, parse_experiment  # noqa: E402
from .experiments import run_experiment  # noqa: E402

__all__ += ["CONTROLLER_CLASSES", "ComputedTorqueOracle", "LinearFilterAdaptiveOFB",
            "PDFiniteDifference", "PDFiniteDifferenceGravity", "SlotineLiOracle",
            "load_experiment", "parse_experiment", "run_experiment"]
