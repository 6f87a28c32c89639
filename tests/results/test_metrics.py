"""The metrics, defined once: the per-sample accumulators of the loops equal the vectorised
series form used for saved results; the settling rule (docs/theory.md §9)."""

import numpy as np
import pytest

from oft_control.results.metrics import (FINAL, LAST_ABOVE, PEAK_CMD, SAMPLES, SATURATED,
                                         accumulate, accumulate_series, new_accumulators,
                                         settling_time, window_starts)


def test_per_sample_accumulation_equals_the_series_form(rng):
    """Random errors and torques for 3 members over 500 samples: `accumulate` sample by sample
    gives, member by member, exactly the row of `accumulate_series` (to 1e-12)."""
    n, steps, members = 3, 500, 3
    t = np.linspace(0, 5.0, steps)
    err = rng.normal(0, 2e-3, (members, steps, n))
    tc = rng.normal(0, 12, (members, steps, n))
    limit = np.array([10.0, 20.0, 30.0])
    ta = np.clip(tc, -limit, limit)
    k_final, k_after = window_starts(t)
    acc = new_accumulators(members, n)
    for k in range(steps):
        accumulate(acc, k, err[:, k], tc[:, k], ta[:, k], limit, k_final, k_after)
    for b in range(members):
        np.testing.assert_allclose(acc[b], accumulate_series(err[b], tc[b], ta[b], limit,
                                                             k_final, k_after), rtol=1e-12)
    assert acc[0, SAMPLES] == steps and 0 < acc[0, SATURATED] < steps
    assert acc[0, LAST_ABOVE] > 0 and acc[0, FINAL] > 0 and acc[0, PEAK_CMD] > 10


@pytest.mark.parametrize("last_above, end, ok, expected", [
    (None, 20.0, True, 0.0),        # never above: settled from the start
    (2.84, 20.0, True, 2.84),       # below for the last 17 s
    (17.9, 20.0, True, 17.9),       # below for the final 2.1 s ≥ 2 s
    (18.5, 20.0, True, None),       # below for 1.5 s only: not settled
    (19.96, 20.0, True, None),      # the compare_two_link case: not settled
    (2.0, 20.0, False, None),       # a diverged run never settles
    (None, 1.0, True, None),        # a 1 s run cannot stay below for the 2 s window: n/a
    (None, 2.0, True, 0.0),         # exactly the window: settled from the start
])
def test_settled_means_below_the_tolerance_for_the_final_window(last_above, end, ok, expected):
    assert settling_time(last_above, end, ok) == expected
