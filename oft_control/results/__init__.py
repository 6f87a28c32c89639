"""What a run leaves behind: `SimResult`, the metrics (defined once, docs/theory.md §9),
atomic and verified storage of results folders, and provenance digests. Imports neither
matplotlib nor meshcat. Public names are imported on first use."""

from .._lazy import attach

_EXPORTS = {
    "SimResult": "sim_result", "compute_metrics": "metrics",
    "SETTLE_TOLERANCE_RAD": "metrics", "METRICS": "metrics", "Metric": "metrics",
    "save_result": "storage", "load_result": "storage",
    "check_output_folder": "storage", "claim_result_folder": "storage",
    "is_result_folder": "storage", "robot_files_digest": "provenance",
    "package_version": "provenance", "export_result": "export",
    "write_owned_files": "storage",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = attach(globals(), _EXPORTS)
