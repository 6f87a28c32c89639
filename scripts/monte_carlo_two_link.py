#!/usr/bin/env python3
"""Python equivalent of experiments/monte_carlo_two_link.toml: 100 Monte Carlo samples over
±10 % link parameters and measurement-noise seeds (adaptive OFT and PD with gravity).

    python scripts/monte_carlo_two_link.py [--out DIR] [--workers N] [--scheduler ADDRESS]
"""

from __future__ import annotations

from oft_control.experiments import script_main

EXPERIMENT = {
    "experiment": {"name": "monte_carlo_two_link", "seed": 7, "workers": 2},
    "robot": {"name": "two_link"},
    "trajectory": {"name": "T1"},
    "simulation": {"duration": 20.0, "theta0_scale": 0.8},
    "sensor": {"sample_rate_hz": 1000.0, "encoder_counts_per_rev": 2 ** 16,
               "noise_std_rad": 2e-5},
    "perturbation": {"parameter_error_pct": 10.0},
    "monte_carlo": {"runs": 100},
    "controllers": [{"name": "adaptive_oft", "preset": "recommended"},
                    {"name": "pd_fd_gravity"}],
}


def main() -> None:
    """Run the experiment (options: --out, --workers, --scheduler)."""
    script_main(EXPERIMENT, "scripts/monte_carlo_two_link.py")


if __name__ == "__main__":
    main()
