"""`oft tune`: gains of the adaptive OFT for one task by a batched, Monte Carlo-robust Optuna
search (`space` what is searched and which conditions hold, `monte_carlo` the members a
candidate is judged on, `objective` its score and the batched simulation, `study` the
resumable search, `study_folder` its locked, self-repairing journal, `limits` the bounds on its
size, `report` the preset file, report and figure it writes, `outputs` how they are written:
one unit, only over files oft wrote)."""

from .._lazy import attach

_EXPORTS = {"SearchSpace": "space", "GainContext": "space", "parse_override": "space",
            "monte_carlo_members": "monte_carlo", "PlantUncertainty": "monte_carlo",
            "score": "objective", "Score": "objective",
            "Evaluator": "objective", "TuneRequest": "study", "prepare": "study",
            "run_study": "study", "write_outputs": "report"}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = attach(globals(), _EXPORTS)
