"""Logs made by oft itself: `simulate_on` a Fourier trajectory and `log_from_result`."""

from __future__ import annotations

import numpy as np

from oft_control.experiments.run_spec import RunSpec
from oft_control.identification.model import IdentificationModel
from oft_control.identification.pipeline import IdentifyOptions, identify
from oft_control.identification.simulated import log_from_result, simulate_on
from oft_control.model.plant_spec import PlantSpec
from oft_control.simulation import SensorModel

from .conftest import ARMATURE, FRICTION, synthetic_log, two_link_trajectory


def test_a_simulated_log_satisfies_the_dynamics(two_link):
    """1 s of the fixed-model OFT on the series (1 kHz sampled): the logged torque at t_k,
    (τ_k−1 + τ_k)/2, equals RNEA(q_k, v_k, central-difference q̈_k) to 2e-3 N·m (the
    truncation error of the difference), and quantised positions are whole counts."""
    spec = RunSpec(robot="two_link", torque_limit=(400.0, 80.0), duration=1.0,
                   controller="oft_fixed_model", theta0_scale=1.0,
                   sensor=SensorModel(sample_rate_hz=1000.0))
    result = simulate_on(spec, two_link_trajectory())
    assert result.status == "ok" and result.config["run_spec"]["trajectory"] == "test"
    log = log_from_result(result, encoder_counts=None, position_noise=0.0, torque_noise=0.0)
    k = np.arange(100, 900, 37)
    a = (result.v[k + 1] - result.v[k - 1]) / 2e-3
    rnea = np.array([two_link.inverse_dynamics(result.q[i], result.v[i], a_i)
                     for i, a_i in zip(k, a)])
    np.testing.assert_allclose(log.tau[k], rnea, atol=2e-3)
    counts = log_from_result(result, encoder_counts=65536).q / (2 * np.pi / 65536)
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)


def test_an_identified_feedforward_quiets_the_loop(two_link):
    """The second pass of an identification: on the plant with friction (f_c = 3, 1 N·m) and
    armature (0, 0.2 kg·m²), the fixed-model OFT with the catalogue θ tracks the series to
    about 1.4e-2 rad; with the consistent fit of a log of that plant as its feedforward
    (links, f_v, f_c, J_m on the friction-aware columns) to below 5 % of that."""
    options = IdentifyOptions(armature=True)
    log = synthetic_log(two_link, two_link_trajectory(), position_noise=1e-5, counts=2 ** 20,
                        torque_noise=0.05, seed=3)
    truth = IdentificationModel(two_link, options.friction, True).theta(
        two_link, FRICTION, armature=ARMATURE)
    found = identify(log, two_link, options, true_theta=truth)
    plant = PlantSpec(friction_terms="viscous+coulomb",
                      friction_coefficients={"viscous": list(FRICTION.viscous),
                                             "coulomb": list(FRICTION.coulomb),
                                             "smoothing": 0.01}, armature=tuple(ARMATURE))
    spec = RunSpec(robot="two_link", torque_limit=(400.0, 80.0), duration=2.0,
                   controller="oft_fixed_model", theta0_scale=1.0,
                   sensor=SensorModel(sample_rate_hz=1000.0), plant=plant)
    errors = []
    for identified in (None, found):
        result = simulate_on(spec, two_link_trajectory(), identified=identified)
        assert result.status == "ok"
        errors.append(np.abs(result.q - result.q_desired).max())
    assert errors[0] > 5e-3 and errors[1] < 0.05 * errors[0], errors
