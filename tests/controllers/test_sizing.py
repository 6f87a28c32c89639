"""Per-joint gains from the torque margin, capped by inertia (docs/theory.md §4)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from oft_control.controllers.sizing import GainSizing, margin_sized_gains
from oft_control.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]


def test_margin_share_and_inertia_cap():
    limit, peak = np.array([150.0, 28.0]), np.array([30.0, 0.5])
    m_ii = np.array([2.0, 0.017])                       # a shoulder and a UR5-like last wrist
    g = margin_sized_gains(limit, peak, m_ii, theta_nominal=[2.0, 0.0, 0.5])
    # shoulder: 0.25 · 120 = 30 N·m < cap 2 · 80² / 100 = 128; wrist: cap 0.017 · 64 = 1.088.
    np.testing.assert_allclose(g.k_stiffness, [30.0, 1.088])
    np.testing.assert_allclose(g.k_damping, g.k_stiffness)
    assert np.all(g.k_damping + g.k_stiffness <= limit - peak)   # feedback within the margin
    # filter mode √(K (B + σ) / M) ≤ ω = 80 rad/s on every joint
    assert np.all(np.sqrt(g.k_stiffness * (g.filter_gain + g.sigma) / m_ii) <= 80 + 1e-9)
    np.testing.assert_allclose(g.adaptation_gain, [20.0, 10 * 2e-3, 5.0])   # 10|θ|, floor 1e-3·max


def test_no_margin_and_bad_sizing():
    with pytest.raises(ConfigError, match=r"no torque margin on joints \[1\]"):
        margin_sized_gains([10.0, 5.0], [1.0, 5.0], [1.0, 1.0], [1.0])
    with pytest.raises(ConfigError, match="share"):
        GainSizing(share=0.8)


def test_sizing_omega_reaches_the_margin_sized_gains():
    """``RunSpec.sizing_omega`` (``--sizing-omega``) is the ω of the inertia cap: on the UR5
    K_ϑ at ω = 30 rad/s is ≤ the default's (80) on every joint and below it on the capped
    ones; given where the gains are not margin-sized (two-link presets, a preset file) or
    ≤ 0, it is refused naming the value."""
    from oft_control.errors import ConfigError
    from oft_control.experiments.run_spec import RunSpec, build_run

    default = build_run(RunSpec(robot="ur5", duration=0.5)).controller.gains
    gentle = build_run(RunSpec(robot="ur5", duration=0.5, sizing_omega=30.0)).controller.gains
    k80, k30 = np.ravel(default.k_stiffness), np.ravel(gentle.k_stiffness)
    assert np.all(k30 <= k80 + 1e-12) and np.any(k30 < 0.5 * k80)
    with pytest.raises(ConfigError, match=r"sizing_omega = 30.0 rad/s: it sizes the "
                                          r"margin-sized gains, and the two-link arm's"):
        build_run(RunSpec(sizing_omega=30.0, duration=0.5))
    with pytest.raises(ConfigError, match=r"sizing_omega = -1.0 rad/s: expected a number > 0"):
        build_run(RunSpec(robot="ur5", sizing_omega=-1.0, duration=0.5))
    preset = ROOT / "examples" / "presets" / "ur5_16bit.toml"
    with pytest.raises(ConfigError, match=r"and a preset file gives the gains; leave "
                                          r"sizing_omega \(--sizing-omega\) out"):
        build_run(RunSpec(robot="ur5", sizing_omega=30.0, duration=0.5,
                          preset_file=str(preset)))
