"""Logs made by oft itself: `simulate_on` a Fourier trajectory and `log_from_result`."""

from __future__ import annotations

import numpy as np

from oft_control.experiments.run_spec import RunSpec
from oft_control.identification.simulated import log_from_result, simulate_on
from oft_control.simulation import SensorModel

from .conftest import two_link_trajectory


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
