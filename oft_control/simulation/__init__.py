"""Closed-loop simulation (docs/theory.md §8): options, the sensor model, the plant, the
reference numpy loop and its compiled twin, single runs and batches.

The controller sees only t and the measured q (an `OracleController` also gets the true v, and
says so in its type). Its state z is integrated together with the plant state (q, v) by
classical RK4 with step `dt`; the reference signals (q_d, Y_d, Ẏ_d, τ_d) are computed once on
the grid of steps and half-steps before the loop.

Only the public names are exported here; the loop's pieces (`plan.make_plan`, `plan.RawRun`,
`run.integrate_numpy`, …) are imported from their modules by the code that composes them.
"""

from .batch import BatchResult, simulate_batch
from .options import BACKENDS, MAX_STEPS, SimulationOptions
from .plant import PinocchioPlant
from .run import simulate
from .sensor import MeasurementNoise, SensorModel, quantize

__all__ = ["BatchResult", "simulate_batch", "BACKENDS", "MAX_STEPS", "SimulationOptions",
           "PinocchioPlant", "simulate", "MeasurementNoise", "SensorModel", "quantize"]
