"""Experiments: TOML files into typed specs, the one run builder (`oft run` is a one-run
experiment), the runner (local processes or Dask; resumable, locked) and its reports.
Public names are imported on first use."""

from .._lazy import attach

_EXPORTS = {
    "RunSpec": "settings", "build_run": "run_spec", "run": "run_spec",
    "load_experiment": "spec", "parse_experiment": "spec", "expand_runs": "spec",
    "run_experiment": "runner",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = attach(globals(), _EXPORTS)
