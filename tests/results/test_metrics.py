"""The metrics, defined once: the per-sample accumulators of the loops equal the vectorised
series form used for saved results; the settling rule (docs/theory.md §9)."""

import numpy as np
import pytest

from oft_control.results.accumulators import accumulate
from oft_control.results.metrics import (AFTER, FINAL, LAST_ABOVE, PEAK_CMD, SAMPLES,
                                         SATURATED, SUM_SQ, accumulate_series, new_accumulators,
                                         settling_time, window_starts)


def test_per_sample_accumulation_equals_the_series_form(rng):
    """Random errors and torques for 3 members over 500 samples: `accumulate` (the compiled
    per-sample arithmetic of both loops) sample by sample gives, member by member, the row of
    the vectorised `accumulate_series` (to 1e-12; q̃ = q_d − q with q_d = 0, q = −q̃)."""
    n, steps, members = 3, 500, 3
    t = np.linspace(0, 5.0, steps)
    err = rng.normal(0, 2e-3, (members, steps, n))
    tc = rng.normal(0, 12, (members, steps, n))
    limit = np.array([10.0, 20.0, 30.0])
    ta = np.clip(tc, -limit, limit)
    k_final, k_after = window_starts(t)
    acc = new_accumulators(members, n)
    for k in range(steps):
        accumulate(acc, k, np.zeros(n), -err[:, k], tc[:, k], ta[:, k], limit, k_final,
                   k_after)
    for b in range(members):
        np.testing.assert_allclose(acc[b], accumulate_series(err[b], tc[b], ta[b], limit,
                                                             k_final, k_after), rtol=1e-12)
    assert acc[0, SAMPLES] == steps and 0 < acc[0, SATURATED] < steps
    assert acc[0, LAST_ABOVE] > 0 and acc[0, FINAL] > 0 and acc[0, PEAK_CMD] > 10


def test_one_sample_on_a_flat_buffer():
    """`accumulate_sample` on one buffer at offsets (the compiled loop's layout), by hand:
    q̃ = (3e-3, −4e-3) rad gives Σq̃² = 2.5e-5 rad², max |q̃| = 4e-3 rad ≥ 1e-3 (last step
    above = k = 7; k ≥ k_final and k ≥ k_after: both maxima 4e-3); τ_cmd = (12, −1) N·m
    against τ_max = (10, 5) N·m: one saturated sample, peaks |τ_cmd| = (12, 1) and
    |τ_a| = (10, 1); the entries around the row are untouched."""
    from oft_control.results.accumulators import accumulate_sample

    n, o_acc = 2, 3
    f = np.full(40, -7.0)
    row = new_accumulators(1, n)[0]
    f[o_acc:o_acc + row.size] = row
    o_ref, o_q, o_tc, o_ta, o_lim = 20, 22, 24, 26, 28
    f[o_ref:o_ref + 2] = [1.003, 0.996]
    f[o_q:o_q + 2] = [1.0, 1.0]
    f[o_tc:o_tc + 2] = [12.0, -1.0]
    f[o_ta:o_ta + 2] = [10.0, -1.0]
    f[o_lim:o_lim + 2] = [10.0, 5.0]
    accumulate_sample(f, o_acc, n, 7, 5, 6, 1e-3, f, o_ref, f, o_q, f, o_tc, f, o_ta, f, o_lim)
    acc = f[o_acc:o_acc + row.size]
    assert acc[LAST_ABOVE] == 7 and acc[SAMPLES] == 1 and acc[SATURATED] == 1
    assert acc[SUM_SQ] == pytest.approx(2.5e-5, rel=1e-9)
    assert acc[FINAL] == pytest.approx(4e-3, rel=1e-9) and acc[AFTER] == acc[FINAL]
    np.testing.assert_array_equal(acc[PEAK_CMD:], [12.0, 1.0, 10.0, 1.0])
    assert (f[:o_acc] == -7.0).all() and (f[o_acc + row.size:o_ref] == -7.0).all()


def test_accumulate_refuses_rows_it_cannot_update_in_place():
    """The numpy loop's `accumulate` writes into the rows it is given: a non-contiguous view
    is refused (a silent copy would lose the figures)."""
    acc = new_accumulators(2, 2)[:, ::2]
    with pytest.raises(ValueError, match="C-contiguous"):
        accumulate(acc, 0, np.zeros(2), np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 2)),
                   np.ones(2), 0, 0)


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


def test_the_metric_table_names_every_summary_figure():
    """`METRICS` holds exactly the keys `compute_metrics` returns (a new figure without an
    entry, or an entry without a figure, fails), each once."""
    from types import SimpleNamespace

    from oft_control.results.metrics import METRICS, compute_metrics

    t = np.linspace(0, 3.0, 31)
    err = np.full((31, 2), 2e-4)
    result = SimpleNamespace(t=t, status="ok", message="", tracking_error=err,
                             torque_limit=np.array([5.0, 5.0]), tau_cmd=np.ones((31, 2)),
                             tau_applied=np.ones((31, 2)), theta_true=np.ones(3),
                             theta_hat=np.ones((31, 3)), wall_time_s=0.1)
    keys = [m.key for m in METRICS]
    assert len(keys) == len(set(keys))
    assert set(compute_metrics(result)) == set(keys)


def test_summary_rows_print_as_oft_run_always_printed():
    """The rows generated from the table read as `oft run`'s summary did before it (the README's
    sample output: "peak torque commanded     (85.3, 9.4) N·m", "time clipped  0.000 s (0.00 %)")."""
    from oft_control.results.metrics import index_cells, summary_rows

    m = {"status": "ok", "message": "", "final_error_rad": 1.234e-4, "settling_time_s": None,
         "max_error_after_5s_rad": None, "rms_error_rad": 1e-4,
         "peak_torque_cmd_Nm": [85.31, 9.4], "peak_torque_applied_Nm": [85.31, 0.0123],
         "torque_limit_Nm": [150.0, 15.0], "saturated_time_s": 0.0, "saturated_fraction": 0.0,
         "theta_true": [1.0, 2.0], "theta_hat_final": list(range(9)), "duration_s": 1.0,
         "wall_time_s": 0.5}
    assert summary_rows(m) == [
        ("status", "ok"), ("final error (last 2 s)", "1.234e-04 rad"),
        ("settling time (1e-3 rad)", "n/a (the run is shorter than the 2 s window)"),
        ("max error after 5 s", "n/a"), ("peak torque commanded", "(85.3, 9.4) N·m"),
        ("peak torque applied", "(85.3, 0.0123) N·m"), ("torque limit", "(150.0, 15.0) N·m"),
        ("time clipped", "0.000 s (0.00 %)"), ("θ true", "(1.000, 2.000)"),
        ("θ̂ final", "9 values")]
    m.update(status="diverged", message="|q| > 1e3", settling_time_s=None, duration_s=20.0)
    assert dict(summary_rows(m))["status"] == "diverged — |q| > 1e3"
    assert dict(summary_rows(m))["settling time (1e-3 rad)"] == "not settled"
    cells = index_cells({**m, "message": ""})
    assert cells["peak_torque_cmd_Nm"] == "85.31;9.4" and cells["status"] == "diverged"
    assert "theta_true" not in cells and "duration_s" not in cells
