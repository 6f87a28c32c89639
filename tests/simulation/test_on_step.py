"""The `on_step(t, q)` observer of a run (what `oft run --live` draws): it sees the plant's
joint positions as the loop computes them, every 10 ms of simulated time, on every loop."""

from __future__ import annotations

import numpy as np
import pytest

from oft_control.experiments.run_spec import RunSpec, build_run, simulate_built
from oft_control.simulation import SensorModel
from oft_control.simulation.options import ON_STEP_PERIOD_S


@pytest.mark.parametrize("case", ["numba", "numpy", "mujoco"])
def test_observer_sees_the_logged_state_every_10_ms(case):
    """0.5 s two-link run: the observer is called at t = 0, 0.01, …, 0.5 s (51 calls, the
    final state included), and each q it sees equals the result's logged q at that t exactly
    (the same numbers, not a recomputation)."""
    import dataclasses

    sensor = SensorModel(sample_rate_hz=1000.0) if case == "mujoco" else SensorModel()
    spec = RunSpec(duration=0.5, sensor=sensor, q0_offset=(0.1, -0.1))
    if case == "mujoco":
        from oft_control.model.plant_spec import PlantSpec
        spec = dataclasses.replace(spec, plant=PlantSpec(engine="mujoco"))
    built = build_run(spec)
    if case == "numpy":
        built = dataclasses.replace(built, options=dataclasses.replace(built.options,
                                                                       backend="numpy"))
    seen = []
    result = simulate_built(built, on_step=lambda t, q: seen.append((t, np.array(q))))
    times = np.array([t for t, _ in seen])
    np.testing.assert_allclose(times, np.arange(51) * ON_STEP_PERIOD_S, atol=1e-12)
    rows = np.searchsorted(result.t, times - 1e-12)
    np.testing.assert_array_equal(np.array([q for _, q in seen]), result.q[rows])
    assert result.config["simulation"]["backend"] == ("numpy" if case == "numpy" else "numba")
