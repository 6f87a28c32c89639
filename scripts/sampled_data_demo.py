#!/usr/bin/env python3
"""The default two-link run (recommended gains, θ̂(0) = 0.8 θ, T1, 20 s) under sampled sensors.

    python scripts/sampled_data_demo.py     # in the venv (source .venv/bin/activate)
"""
from dataclasses import replace
from oft_control.experiments.run_spec import RunSpec, build_run
from oft_control import simulate
from oft_control.simulation.sensor import SensorModel
b = build_run(RunSpec())
print("| sensor | status | final error (rad) | settling (s) | peak applied τ (N·m) | clipped |")
print("|---|---|---|---|---|---|")
for label, sensor in [("continuous", SensorModel()),
                      ("1 kHz ZOH, exact", SensorModel(sample_rate_hz=1000.0)),
                      ("1 kHz, 16-bit encoder", SensorModel(sample_rate_hz=1000.0, encoder_counts_per_rev=2**16)),
                      ("1 kHz, 16-bit, delay 1", SensorModel(sample_rate_hz=1000.0, encoder_counts_per_rev=2**16, delay_samples=1)),
                      ("1 kHz, 12-bit encoder", SensorModel(sample_rate_hz=1000.0, encoder_counts_per_rev=2**12)),
                      ("250 Hz, 16-bit", SensorModel(sample_rate_hz=250.0, encoder_counts_per_rev=2**16))]:
    r = simulate(b.robot, b.controller, replace(b.options, sensor=sensor), b.regressor)
    m = r.metrics()
    print(f"| {label} | {m['status']} | {m['final_error_rad']:.2e} | {'not settled' if m['settling_time_s'] is None else format(m['settling_time_s'], '.3f')} | ({m['peak_torque_applied_Nm'][0]:.1f}, {m['peak_torque_applied_Nm'][1]:.1f}) | {100*m['saturated_fraction']:.2f} % |")
print("hold_reference=False:")
print("| sensor | status | final error (rad) | settling (s) |")
print("|---|---|---|---|")
for label, sensor in [("1 kHz ZOH, exact", SensorModel(sample_rate_hz=1000.0)), ("1 kHz, 16-bit encoder", SensorModel(sample_rate_hz=1000.0, encoder_counts_per_rev=2**16))]:
    r = simulate(b.robot, b.controller, replace(b.options, sensor=sensor, hold_reference=False), b.regressor)
    m = r.metrics()
    print(f"| {label} | {m['status']} | {m['final_error_rad']:.2e} | {'not settled' if m['settling_time_s'] is None else format(m['settling_time_s'], '.3f')} |")
