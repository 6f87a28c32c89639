"""Check a preset file on a Monte Carlo set (``oft tune … --verify FILE``): the worst-case
figures of its gains on the members of a task, e.g. with a fresh seed and more members than it
was tuned on. Nothing is written."""

from __future__ import annotations

import logging
from pathlib import Path

from ..controllers import load_preset_file, preset_gains
from ..experiments.run_spec import check_preset_sizes, preset_context
from .objective import Evaluator, Score, score

log = logging.getLogger(__name__)


def verify_preset(task, path: Path) -> tuple[Score, list[dict]]:
    """(worst-case score, per-member metrics) of the preset at `path` on `task`'s members
    (`study.prepare`); a preset of another arm is refused (`check_preset_sizes`), one tuned
    for another task is warned about as ``oft run`` does (`PresetFile.mismatches`), and so
    are gains that break a condition of docs/theory.md §4 (`OFTGains.broken_conditions`)."""
    preset = load_preset_file(path)
    gains = preset_gains(preset)
    check_preset_sizes(preset, gains, task.built.robot, task.built.regressor,
                       friction=bool(task.request.spec.adapt_friction))
    for line in preset.mismatches(preset_context(task.built.spec, task.built.robot)):
        log.warning("preset %s: %s", preset.path, line)
    for line in gains.broken_conditions():
        log.warning("gains (preset file %s): %s", preset.path, line)
    if preset.extra.get("settled") is False:
        log.warning("preset %s: written by oft tune --write-unsettled (its search found no "
                    "candidate that settled on every member)", preset.path)
    setup = task.built.setup
    if len(task.context.gamma_friction) and len(gains.adaptation_gain) \
            != setup.regressor.num_parameters:
        gains = gains.with_values(adaptation_gain=list(gains.adaptation_gain) + list(
            setup.oft_gains.adaptation_gain[len(gains.adaptation_gain):]))
    with Evaluator(setup, task.members, task.request.spec.duration,
                   task.request.workers, scheduler=task.request.scheduler) as ev:
        metrics = ev.member_metrics([gains])[0]
    return score(metrics, task.request.spec.duration, task.request.torque_headroom,
                 task.request.error_margin), metrics
