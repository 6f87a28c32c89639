"""The compiled kernels' caches: is the next run going to compile, and filling them.

numba compiles the kernels of `simulation.kernels` on their first call and caches the machine
code next to their files (``kernels/__pycache__/*.nbi`` and ``.nbc``, or under
``NUMBA_CACHE_DIR``); later processes load it in well under a second. The same kernels built
ahead of time (`kernels.ahead_of_time`) load without numba at all. ``make`` fills both once
after installing (``python -m oft_control.simulation.warm``), and ``oft run`` announces a
compile when it finds neither.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

log = logging.getLogger(__name__)

COMPILE_SECONDS = "≈ 10–20 s on an idle machine"
"""What the first compile takes on the 2-core reference machine (stated in the announcement)."""


ENTRY_INDEX = "steps._stage-*.nbi"
"""numba's index file of the compiled loop's entry point (`kernels.steps._stage`, which compiles
every kernel function it calls)."""


def cache_is_cold() -> bool:
    """True when the next compiled run compiles first: no ahead-of-time module of today's key
    and no cached index of the compiled loop's entry point
    (`oft_control/simulation/kernels/steps.py`). A stale JIT cache counts as warm."""
    from .kernels.ahead_of_time import SWITCH, module_path

    if os.environ.get(SWITCH, "1").strip() != "0" and module_path() is not None:
        return False
    custom = os.environ.get("NUMBA_CACHE_DIR")
    place = (Path(custom) if custom
             else Path(__file__).resolve().parent / "kernels" / "__pycache__")
    return not (place.is_dir() and any(place.rglob(ENTRY_INDEX)))


@contextmanager
def jit_kernels() -> Iterator[None]:
    """Within: this process runs the kernels on numba's JIT (`kernels.ahead_of_time.SWITCH`)."""
    from .kernels.ahead_of_time import SWITCH, entry_points

    before = os.environ.get(SWITCH)
    os.environ[SWITCH] = "0"
    entry_points.cache_clear()
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(SWITCH, None)
        else:
            os.environ[SWITCH] = before
        entry_points.cache_clear()


def warm() -> float:
    """Compile (or load) numba's JIT kernels by two 10 ms runs of the two-link arm, continuous
    and sampled at 1 kHz, and the numpy loop's compiled metric accumulator by one sample;
    returns the wall time, s."""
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
    with jit_kernels():
        for sensor in (SensorModel(), SensorModel(sample_rate_hz=1000.0)):
            ctrl = AdaptiveOFT(regressor, paper_trajectory("T1"),
                               two_link_preset("recommended"), 0.8 * theta)
            simulate(robot, ctrl, SimulationOptions(duration=0.01, sensor=sensor,
                                                    backend="numba"))
    two = np.zeros((1, 2))
    accumulate(new_accumulators(1, 2), 0, np.zeros(2), two, two, two, np.ones(2), 0, 0)
    return time.perf_counter() - start


def build_ahead_of_time() -> int:
    """Build the ahead-of-time module (`kernels.ahead_of_time.build`) and report it. A failed
    build (no C compiler, a numba without ``pycc``) leaves runs on numba's JIT: reported, and
    the exit status is 0 unless ``--strict`` is given."""
    from .kernels.ahead_of_time import build

    start = time.perf_counter()
    try:
        path = build()
    except Exception as exc:   # the compiler's or numba's own errors: any of them
        print(f"oft_control: the ahead-of-time kernels were not built ({type(exc).__name__}: "
              f"{exc}); runs use numba's JIT, ≈ 0.5 s more per process", file=sys.stderr)
        return 1 if "--strict" in sys.argv[1:] else 0
    print(f"oft_control: ahead-of-time kernels built in {time.perf_counter() - start:.1f} s "
          f"({path})")
    return 0


if __name__ == "__main__":
    cold = cache_is_cold()
    seconds = warm()
    print(f"oft_control: simulation kernels {'compiled' if cold else 'loaded from the cache'} "
          f"in {seconds:.1f} s")
    sys.exit(build_ahead_of_time())
