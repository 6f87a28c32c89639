#!/usr/bin/env python3
"""Python equivalent of experiments/compare_two_link.toml: the adaptive OFT against every
baseline on the two-link arm (16-bit encoder at 1 kHz, θ̂(0) = 0.8 θ, 0.2 rad initial offset).

    python scripts/compare_two_link.py [--out DIR] [--workers N] [--scheduler ADDRESS]
"""

from __future__ import annotations

from oft_control.experiments import script_main

EXPERIMENT = {
    "experiment": {"name": "compare_two_link", "seed": 2026, "workers": 2,
                   "description": "Two-link arm, T1, 20 s, 16-bit encoder at 1 kHz, "
                                  "q(0) = q_d(0) + 0.2 rad, θ̂(0) = 0.8 θ."},
    "robot": {"name": "two_link", "torque_limit": [150.0, 15.0]},
    "trajectory": {"name": "T1"},
    "simulation": {"duration": 20.0, "dt": 0.001, "q0_offset": [0.2, 0.2], "theta0_scale": 0.8},
    "sensor": {"sample_rate_hz": 1000.0, "encoder_counts_per_rev": 2 ** 16},
    "controllers": [
        {"name": "adaptive_oft", "preset": "recommended"},
        {"name": "oft_fixed_model"},                                   # wrong model 0.8 θ
        {"name": "oft_fixed_model", "label": "oft_fixed_model_exact", "model_scale": 1.0},
        {"name": "lf_adaptive_ofb"},
        {"name": "pd_fd"},
        {"name": "pd_fd_gravity"},
        {"name": "computed_torque_oracle", "model_scale": 1.0},        # the ideal upper bound
        {"name": "slotine_li_oracle"},
    ],
}


def main() -> None:
    """Run the experiment (options: --out, --workers, --scheduler)."""
    script_main(EXPERIMENT, "scripts/compare_two_link.py")


if __name__ == "__main__":
    main()
