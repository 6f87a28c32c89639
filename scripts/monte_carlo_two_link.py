#!/usr/bin/env python3
"""Python equivalent of experiments/monte_carlo_two_link.toml: 100 Monte Carlo samples over
±10 % link parameters and measurement-noise seeds (adaptive OFT and PD with gravity).

    python scripts/monte_carlo_two_link.py [--out DIR] [--workers N] [--scheduler ADDRESS]
"""

from __future__ import annotations

import argparse

from oft_control.experiment_spec import parse_experiment
from oft_control.experiments import run_experiment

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
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=None, help="experiment folder (default results/<name>)")
    parser.add_argument("--workers", type=int, default=None, help="local processes")
    parser.add_argument("--scheduler", default=None, help="Dask scheduler address")
    args = parser.parse_args()
    spec = parse_experiment(EXPERIMENT, "scripts/monte_carlo_two_link.py")
    report = run_experiment(spec, output=args.out, workers=args.workers, scheduler=args.scheduler)
    print(report.table)
    print(f"{report.executed} runs done, {report.skipped} skipped; results in {report.folder}")


if __name__ == "__main__":
    main()
