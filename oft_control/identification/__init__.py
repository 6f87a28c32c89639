"""Identification of an arm from a torque log (docs/identification.md): the log format and
its checks, the filters, the base-parameter + friction regressor, least squares and the
physically consistent fit, held-out validation, exciting Fourier trajectories, and the files
that hand the result to `oft run` and experiments. Public names are imported on first use."""

from .._lazy import attach

_EXPORTS = {
    "TorqueLog": "log", "read_log": "log", "write_log": "log",
    "filter_log": "filtering", "FilteredLog": "filtering",
    "IdentificationModel": "model",
    "least_squares_fit": "estimation", "consistent_fit": "estimation",
    "IdentifyOptions": "pipeline", "Identification": "pipeline", "identify": "pipeline",
    "format_report": "report", "report_dict": "report",
    "FourierTrajectory": "fourier", "write_trajectory_csv": "fourier",
    "read_trajectory_csv": "fourier",
    "design_excitation": "excitation", "ExcitationDesign": "excitation",
    "simulate_on": "simulated", "log_from_result": "simulated",
    "write_identified_urdf": "outputs", "write_theta0_file": "outputs",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = attach(globals(), _EXPORTS)
