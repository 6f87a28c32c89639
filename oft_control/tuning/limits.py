"""Upper bounds on the size of an `oft tune` search, checked before anything is built (the
command line's argument types and `study.prepare` both use them; no numpy here).

A 6 s two-link run costs ≈ 0.04 s of a core and a 20 s Panda run ≈ 0.3 s: the largest search
allowed, `MAX_SIMULATIONS` runs, is days of a core — beyond it a search is a typo.
"""

from __future__ import annotations

from ..errors import ConfigError

MAX_TRIALS = 100_000
"""Candidates of one study."""
MAX_BATCH = 1_000
"""Candidates per batch (simulated together: one batch of this many runs per member)."""
MAX_MONTE_CARLO = 1_000
"""Monte Carlo members per candidate."""
MAX_SIMULATIONS = 10_000_000
"""Runs of one study: trials × members."""


def check_sizes(trials: int, batch: int, monte_carlo: int) -> None:
    """Refuse a search whose size exceeds a bound, naming the value, the bound and the flag."""
    for name, flag, value, limit in (("trials", "--trials", trials, MAX_TRIALS),
                                     ("batch", "--batch", batch, MAX_BATCH),
                                     ("monte carlo size", "--monte-carlo", monte_carlo,
                                      MAX_MONTE_CARLO)):
        if value > limit:
            raise ConfigError(f"{name} {value}: at most {limit:,} ({flag})", value=value,
                              valid=(1, limit))
    if trials * monte_carlo > MAX_SIMULATIONS:
        raise ConfigError(f"{trials:,} trials × {monte_carlo:,} members = "
                          f"{trials * monte_carlo:,} runs: at most {MAX_SIMULATIONS:,} per study "
                          f"(lower --trials or --monte-carlo)", value=trials * monte_carlo,
                          valid=(1, MAX_SIMULATIONS))

PARAMETER_ERROR_PCT = 10.0
"""Default ± spread of the link inertial parameters of Monte Carlo members m ≥ 1, %."""
FRICTION_ERROR_PCT = 50.0
"""Default ± spread of the friction levels of members m ≥ 1, %."""
ARMATURE_ERROR_PCT = 50.0
"""Default ± spread of the armature (rotor inertia) of members m ≥ 1, %."""
Q0_SPREAD_RAD = 0.01
"""Default ± spread of the initial offsets of members m ≥ 1, rad."""
