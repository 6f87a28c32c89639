"""The compiled kernels' cache: is it cold (the next run compiles, ≈ 10–20 s), and warming it.

numba compiles the kernels of `simulation.kernels` on their first call and caches the machine
code next to their files (``kernels/__pycache__/*.nbi`` and ``.nbc``, or under
``NUMBA_CACHE_DIR``); later processes load it in well under a second. ``make`` warms the
cache once after installing (``python -m oft_control.simulation.warm``), and ``oft run``
announces a compile when it finds the cache cold.
"""

from __future__ import annotations

import logging
import os
import time
from pathlib import Path

log = logging.getLogger(__name__)

COMPILE_SECONDS = "≈ 10–20 s on an idle machine"
"""What the first compile takes on the 2-core reference machine (stated in the announcement)."""


ENTRY_INDEX = "steps._stage-*.nbi"
"""numba's index file of the compiled loop's entry point (`kernels.steps._stage`, which compiles
every kernel function it calls)."""


def cache_is_cold() -> bool:
    """True when no cached index of the compiled loop's entry point is found
    (`oft_control/simulation/kernels/steps.py`): the next compiled run compiles first. A stale
    cache (a kernel file edited since) counts as warm."""
    custom = os.environ.get("NUMBA_CACHE_DIR")
    place = (Path(custom) if custom
             else Path(__file__).resolve().parent / "kernels" / "__pycache__")
    return not (place.is_dir() and any(place.rglob(ENTRY_INDEX)))


def warm() -> float:
    """Compile (or load) the kernels by two 10 ms runs of the two-link arm, continuous and
    sampled at 1 kHz, and the numpy loop's compiled metric accumulator by one sample; returns
    the wall time, s."""
    import numpy as np

    from ..controllers.adaptive_oft import AdaptiveOFT
    from ..controllers.presets import two_link_preset
    from ..model.catalog import load_robot
    from ..regressor.two_link import TwoLinkRegressor
    from ..results.accumulators import accumulate
    from ..results.metrics import new_accumulators
    from ..trajectory import paper_trajectory
    from .options import SimulationOptions
    from .run import simulate
    from .sensor import SensorModel

    start = time.perf_counter()
    robot, regressor = load_robot("two_link"), TwoLinkRegressor()
    theta = regressor.true_parameters(robot)
    for sensor in (SensorModel(), SensorModel(sample_rate_hz=1000.0)):
        ctrl = AdaptiveOFT(regressor, paper_trajectory("T1"), two_link_preset("recommended"),
                           0.8 * theta)
        simulate(robot, ctrl, SimulationOptions(duration=0.01, sensor=sensor, backend="numba"))
    two = np.zeros((1, 2))
    accumulate(new_accumulators(1, 2), 0, np.zeros(2), two, two, two, np.ones(2), 0, 0)
    return time.perf_counter() - start


if __name__ == "__main__":
    cold = cache_is_cold()
    seconds = warm()
    print(f"oft_control: simulation kernels {'compiled' if cold else 'loaded from the cache'} "
          f"in {seconds:.1f} s")
