"""oft_control: adaptive output-feedback tracking control of robot arms with bounded torques.

Flat public API (see README.md; the theory is docs/theory.md). Units: rad, rad/s, N·m, s.
Names are imported on first use, so ``import oft_control`` costs almost nothing and changes
nothing in the process (no environment variable, no heavy import).
"""

from ._lazy import attach
from ._version import __version__  # noqa: F401

_EXPORTS = {
    # model
    "Robot": "model.robot", "load_robot": "model.catalog", "available_robots": "model.catalog",
    "MultiSineTrajectory": "trajectory", "TrajectorySample": "trajectory",
    "home_trajectory": "trajectory", "paper_trajectory": "trajectory",
    "SplineTrajectory": "trajectory_file", "load_trajectory_file": "trajectory_file",
    "fit_spline": "trajectory_file",
    "JointFriction": "model.friction", "PlantSpec": "model.plant_spec",
    # regressor
    "Regressor": "regressor.base", "TwoLinkRegressor": "regressor.two_link",
    "BaseParameterRegressor": "regressor.base_parameters",
    "FrictionAwareRegressor": "regressor.friction",
    # controllers
    **{name: "controllers" for name in (
        "AdaptiveOFT", "Controller", "FixedModelOFT", "OFTGains", "OracleController",
        "ReferenceSample", "two_link_preset", "GainSizing", "margin_sized_gains",
        "CONTROLLER_CLASSES", "ComputedTorqueOracle", "LinearFilterAdaptiveOFB",
        "PDFiniteDifference", "PDFiniteDifferenceGravity", "SlotineLiOracle",
        "check_feasibility", "required_torque", "load_preset_file", "build_controller")},
    # simulation
    **{name: "simulation" for name in (
        "SimulationOptions", "simulate", "BatchResult", "simulate_batch", "SensorModel",
        "PinocchioPlant")},
    # results
    "SimResult": "results.sim_result", "compute_metrics": "results.metrics",
    "load_result": "results.storage", "save_result": "results.storage",
    "export_result": "results.export",
    # experiments
    "RunSpec": "experiments.run_spec", "build_run": "experiments.run_spec",
    "run": "experiments.run_spec", "load_experiment": "experiments.spec",
    "parse_experiment": "experiments.spec", "run_experiment": "experiments.runner",
    "OnlineController": "experiments.online", "OnlineRecorder": "experiments.online_record",
    "TickError": "experiments.online",
    # identification
    **{name: "identification" for name in (
        "identify", "IdentifyOptions", "read_log", "design_excitation", "FourierTrajectory")},
    # diagnostics
    "CheckReport": "diagnostics", "check_robot": "diagnostics",
    # errors
    "ConfigError": "errors", "InfeasibleTrajectoryError": "errors", "OftError": "errors",
    "ResultError": "errors", "RobotLoadError": "errors",
}
__all__ = sorted(_EXPORTS) + ["__version__"]
__getattr__, __dir__ = attach(globals(), _EXPORTS)
