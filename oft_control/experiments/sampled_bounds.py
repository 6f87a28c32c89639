"""The sampled loop's stability bounds of a built run (docs/theory.md §8): the feedback's g*
and the adaptive law's g*_Γ, checked before a sampled run (`check_sampled_run`, called by
`run_spec.build_run`) and before `oft tune` simulates a candidate (`tuning.objective`)."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from ..controllers.base import Controller
from ..controllers.gains import OFTGains
from ..controllers.sizing import check_sampled_gains, warn_adaptation_bound
from ..controllers.stability import ArmPostures, SampledLoop

if TYPE_CHECKING:
    from .run_spec import BuiltRun


def sampled_loop(built: BuiltRun) -> SampledLoop | None:
    """The sampled loop of a built run: its sensor's sampling and the plant's actuator lag
    (None in continuous time)."""
    return SampledLoop.of(built.spec.sensor, built.plant.actuator_time_constant)


def sampled_stability_factor(built: BuiltRun, gains) -> float:
    """g* of OFT gains (an `OFTGains`, e.g. a tuning candidate) in the sampled loop of a built
    run (docs/theory.md §8): below 1 the linearised sampled loop is unstable, below
    `sizing.WARN_MARGIN` `oft run` warns; ∞ in continuous time. For a search to penalise or
    refuse candidates before simulating them."""
    loop = sampled_loop(built)
    if built.postures is None or loop is None:
        return float("inf")
    from ..controllers.stability import arm_stability_bound

    n, p = built.robot.nv, built.setup.regressor.num_parameters
    return arm_stability_bound(gains.validated(n, p), built.postures, loop).factor


def model_adaptation_postures(built: BuiltRun) -> ArmPostures | None:
    """The run's postures with the model's regressor Y_d along them (None in continuous time):
    what the adaptive law's sampled bound reads (`adaptation_gains_of_model`)."""
    if built.postures is None:
        return None
    return built.postures.with_regressor(built.regressor, built.trajectory)


def adaptation_gains_of_model(built: BuiltRun, gains) -> OFTGains:
    """Validated OFT gains with Γ cut to the model's parameters: the adaptive law's sampled
    bound covers those columns only (docs/theory.md §8; the friction columns' Y_d, e.g.
    tanh(q̇_d/ε), is far from frozen over a period)."""
    p = built.regressor.num_parameters
    valid = gains.validated(built.robot.nv, built.setup.regressor.num_parameters)
    gamma = np.broadcast_to(np.atleast_1d(np.asarray(valid.adaptation_gain, float)),
                            (built.setup.regressor.num_parameters,))
    return replace(valid, adaptation_gain=np.array(gamma[:p]))


def check_sampled_run(built: BuiltRun, controller: Controller, source: str,
                      sized: bool = False) -> None:
    """Check the OFT gains of `controller` against the sampled loop's bounds of `built`:
    the feedback's (`sizing.check_sampled_gains`: refused when unstable, a warning below the
    margin) and, for the adaptive law, unless the gains are the margin-sized ones (`sized`:
    within that bound by construction), the adaptive law's (`sizing.warn_adaptation_bound`:
    a warning when unstable). Nothing in continuous time or for a law without OFT gains.
    `source` names the gains' origin."""
    gains = getattr(controller, "gains", None)
    loop = sampled_loop(built)
    if built.postures is None or loop is None or not isinstance(gains, OFTGains):
        return
    check_sampled_gains(gains, built.postures, loop, built.robot.joint_names, source=source)
    from ..controllers.adaptive_oft import AdaptiveOFT

    if isinstance(controller, AdaptiveOFT) and not sized:
        postures = model_adaptation_postures(built)
        assert postures is not None                 # sampled: the run has postures
        warn_adaptation_bound(adaptation_gains_of_model(built, gains), postures, loop,
                              built.regressor.parameter_names, source=source)
