#!/usr/bin/env python3
"""Python equivalent of experiments/payload_ur5.toml: the UR5 with an unknown 2 kg
payload (models = the UR5 as loaded; 16-bit encoder at 1 kHz).

    python scripts/payload_ur5.py [--out DIR] [--workers N] [--scheduler ADDRESS]
"""

from __future__ import annotations

from oft_control.experiments import script_main

EXPERIMENT = {
    "experiment": {"name": "payload_ur5", "seed": 5, "workers": 2,
                   "description": "UR5, home trajectory, 20 s, unknown 2 kg payload."},
    "robot": {"name": "ur5"},
    "simulation": {"duration": 20.0, "dt": 0.001, "theta0_scale": 1.0},
    "sensor": {"sample_rate_hz": 1000.0, "encoder_counts_per_rev": 2 ** 16},
    "perturbation": {"payload_mass_kg": 2.0, "payload_com_m": [0.0, 0.1323, 0.0]},
    "controllers": [{"name": n} for n in ("adaptive_oft", "oft_fixed_model", "pd_fd_gravity",
                                          "computed_torque_oracle", "slotine_li_oracle")],
}


def main() -> None:
    """Run the experiment (options: --out, --workers, --scheduler)."""
    script_main(EXPERIMENT, "scripts/payload_ur5.py")


if __name__ == "__main__":
    main()
