#!/usr/bin/env python3
"""Python equivalent of experiments/gain_sweep_two_link.toml: a 3 × 3 × 3 grid over the
adaptive OFT's K_σ, K_ϑ and Γ (factors of the recommended preset).

    python scripts/gain_sweep_two_link.py [--out DIR] [--workers N] [--scheduler ADDRESS]
"""

from __future__ import annotations

from oft_control.experiments import script_main

EXPERIMENT = {
    "experiment": {"name": "gain_sweep_two_link", "seed": 11, "workers": 2},
    "robot": {"name": "two_link"},
    "trajectory": {"name": "T1"},
    "simulation": {"duration": 20.0, "theta0_scale": 0.8},
    "sensor": {"sample_rate_hz": 1000.0, "encoder_counts_per_rev": 2 ** 16},
    "controllers": [{"name": "adaptive_oft", "preset": "recommended"}],
    "sweep": {
        "controllers.adaptive_oft.gain_scale.k_stiffness": [0.5, 1.0, 1.5],
        "controllers.adaptive_oft.gain_scale.k_damping": [0.5, 1.0, 1.5],
        "controllers.adaptive_oft.gain_scale.adaptation_gain": [0.3, 1.0, 3.0],
    },
}


def main() -> None:
    """Run the experiment (options: --out, --workers, --scheduler)."""
    script_main(EXPERIMENT, "scripts/gain_sweep_two_link.py")


if __name__ == "__main__":
    main()
