"""The compiled (numba) loop: the steps of `loop_numpy` for controllers that opt in.

A controller opts in through `Controller.kernel_parameters` (the OFT controllers: the law
τ = Y_d θ̂ + K_ϑ tanh ϑ + K_σ tanh σq̃ with θ̂ adaptive or fixed). One call of `_stage` does,
for every batch member, the RK4 bookkeeping of one stage and one evaluation of the law; the
plant between two calls stays Pinocchio (``pin.aba`` for one run, ``pin.abaInParallel`` for a
batch), with the plant's friction subtracted inside the kernel. Everything the kernel touches
lives in one flat float buffer and one int array (each array argument of a numba call costs
≈ 0.3 µs to unbox); the layout of both is defined once, in Python (`layout`: `CONFIG`,
`WORK_ROW`), and the kernel reads its offsets from the int array.

The steps mirror `loop_numpy.NumpyLoop`: `_finish_step` (RK4 combination and divergence,
`NumpyLoop.rk4_step`/`accept`), `_read_sensor` (`measure`), `_control` (the law),
`_plant_input` (saturation and friction), `_accumulate` (`observe`; the per-sample metric
arithmetic `results.accumulators.accumulate_sample` is the numpy loop's too), `_log_row`
(`record`). The arithmetic follows the numpy loop operation by operation; only the small
matrix–vector products sum in another order, so the two agree to rounding (≈ 1e-13 rad over
a 20 s run), and a batch member equals its single run bit for bit.

The modules, one concept each: `layout` (the buffer layout), `law` (reading, law, plant
input), `observe` (log row, metric accumulators), `steps` (the RK4 stages), `loop` (the
buffer of a run and the time loop, `integrate`, `integrate_external`), `sample` (one
controller stepped sample by sample, for `experiments.online`) and `sample_buffer` (its
buffer), `ahead_of_time` (the same kernels compiled into an extension module, which the loops
use when it is built: no numba import, no JIT start). Only `law`, `observe`, `steps` and
`sample` import numba.
"""

from __future__ import annotations

from .ahead_of_time import entry_points
from .layout import W_QM, W_Z, log_offsets, work_offsets
from .loop import integrate, integrate_external
from .sample_buffer import sample_buffer

__all__ = ["W_QM", "W_Z", "entry_points", "integrate", "integrate_external", "log_offsets",
           "sample_buffer", "sample_step", "unsupported", "work_offsets"]


def sample_step():
    """The compiled per-sample step (`sample._sample_step`) of this process's kernels
    (`ahead_of_time.entry_points`)."""
    return entry_points().sample_step


def unsupported(controllers, plant=None) -> str:
    """Why the kernel cannot run these controllers on this plant ('' when it can)."""
    bad = sorted({type(c).__name__ for c in controllers if c.kernel_parameters() is None})
    if bad:
        return f"the kernel implements the OFT law only (Controller.kernel_parameters), not {bad}"
    if plant is not None and plant.has_lag:
        return "the kernel has no actuator-lag state"
    if plant is not None and plant.friction is not None \
            and getattr(plant.friction, "to_flat", None) is None:
        return f"the kernel cannot evaluate the friction model {type(plant.friction).__name__}"
    return ""
