"""The summary metrics of a run, defined once (docs/theory.md §9).

Both integration loops (numpy and compiled) and batches accumulate the same per-member
figures while they run (`Accumulators`); a saved result computes them from its arrays with the
same code (`compute_metrics`), and `metrics_from_accumulators` turns either into the summary.

* final error: max over joints of |q̃| over the last `FINAL_WINDOW_S` seconds, rad;
* settling time: the last time max_i |q̃_i| ≥ `SETTLE_TOLERANCE_RAD`; a run counts as settled
  only if the error then stays below the tolerance for at least the final window before the
  end (otherwise None, "not settled"), so a settled run always has a final error below it;
  a run shorter than the final window has no settling time (None, shown as n/a);
* max error after `AFTER_S` s, RMS error over all samples and joints, peak |τ_cmd| and
  |τ_applied| per joint, and the fraction (and time) of samples with any |τ_cmd,i| > τ_i^max.
"""

from __future__ import annotations

import numpy as np

SETTLE_TOLERANCE_RAD = 1e-3
"""Tracking-error threshold of the settling time, rad."""
FINAL_WINDOW_S = 2.0
"""Window of the final-error metric (and the settled-for-at-least span), s."""
AFTER_S = 5.0
"""The 'max error after' metric starts here, s (the paper's claim: below 1e-3 rad within 5 s)."""

STREAM_FIELDS = ("last_above_step", "sum_sq_error", "final_error", "max_error_after",
                 "saturated_steps", "samples")
"""Columns 0…5 of a member's accumulator row; then peak |τ_cmd| (n) and peak |τ_applied| (n)."""
(LAST_ABOVE, SUM_SQ, FINAL, AFTER, SATURATED, SAMPLES) = range(len(STREAM_FIELDS))
PEAK_CMD = len(STREAM_FIELDS)
"""Column of the first peak |τ_cmd|; peak |τ_applied| starts at PEAK_CMD + n."""


def new_accumulators(members: int, n: int) -> np.ndarray:
    """Zeroed accumulator rows (B, 6 + 2n), with 'last step above the tolerance' = −1."""
    acc = np.zeros((members, PEAK_CMD + 2 * n))
    acc[:, LAST_ABOVE] = -1
    return acc


def window_starts(step_times: np.ndarray) -> tuple[int, int]:
    """(first index inside the final window, first index with t ≥ AFTER_S) of a time grid."""
    t = np.asarray(step_times, float)
    final = int(np.flatnonzero(t >= t[-1] - FINAL_WINDOW_S)[0])
    after = np.flatnonzero(t >= AFTER_S)
    return final, int(after[0]) if after.size else t.size


def accumulate(acc: np.ndarray, k: int, q_err: np.ndarray, tau_cmd: np.ndarray,
               tau_applied: np.ndarray, limit: np.ndarray, k_final: int, k_after: int) -> None:
    """Add sample k (arrays (B, n)) to the accumulator rows `acc` (B, 6 + 2n) in place."""
    n = q_err.shape[-1]
    err = np.max(np.abs(q_err), axis=1)
    acc[err >= SETTLE_TOLERANCE_RAD, LAST_ABOVE] = k
    acc[:, SUM_SQ] += np.sum(q_err * q_err, axis=1)
    if k >= k_final:
        np.maximum(acc[:, FINAL], err, out=acc[:, FINAL])
    if k >= k_after:
        np.maximum(acc[:, AFTER], err, out=acc[:, AFTER])
    acc[:, SATURATED] += np.any(np.abs(tau_cmd) > limit, axis=1)
    acc[:, SAMPLES] += 1
    np.maximum(acc[:, PEAK_CMD:PEAK_CMD + n], np.abs(tau_cmd), out=acc[:, PEAK_CMD:PEAK_CMD + n])
    np.maximum(acc[:, PEAK_CMD + n:], np.abs(tau_applied), out=acc[:, PEAK_CMD + n:])


def settling_time(last_above_time: float | None, end_time: float, ok: bool) -> float | None:
    """The settling time (s) from the last time the error was above the tolerance, or None.

    None when the run diverged, is shorter than the final window (it cannot show the error
    staying below the tolerance that long), or the error was not below the tolerance for at
    least the final window before the end; 0.0 when it never was above.
    """
    if not ok or end_time < FINAL_WINDOW_S * (1 - 1e-9):
        return None
    if last_above_time is None:
        return 0.0
    if last_above_time > end_time - FINAL_WINDOW_S:
        return None
    return float(last_above_time)


def metrics_from_accumulators(acc: np.ndarray, times: np.ndarray, last: int, ok: bool,
                              limit: np.ndarray) -> dict:
    """The error and torque metrics of one member from its accumulator row.

    `times` are the sample times (s) the accumulator saw indices into, `last` the index of
    its last sample. Keys: duration_s, final_error_rad (NaN for a diverged run: its window is
    incomplete), settling_time_s, max_error_after_5s_rad, rms_error_rad, peak torques,
    torque_limit_Nm, saturated_fraction, saturated_time_s.
    """
    n = limit.size
    end = float(times[last])
    samples = max(float(acc[SAMPLES]), 1.0)
    above = int(acc[LAST_ABOVE])
    fraction = float(acc[SATURATED] / samples)
    after_seen = times[last] >= AFTER_S
    return {
        "duration_s": end,
        "final_error_rad": float(acc[FINAL]) if ok else float("nan"),
        "settling_time_s": settling_time(float(times[above]) if above >= 0 else None, end, ok),
        "max_error_after_5s_rad": float(acc[AFTER]) if after_seen else None,
        "rms_error_rad": float(np.sqrt(acc[SUM_SQ] / (samples * n))),
        "peak_torque_cmd_Nm": acc[PEAK_CMD:PEAK_CMD + n].tolist(),
        "peak_torque_applied_Nm": acc[PEAK_CMD + n:PEAK_CMD + 2 * n].tolist(),
        "torque_limit_Nm": np.asarray(limit, float).tolist(),
        "saturated_fraction": fraction,
        "saturated_time_s": fraction * end,
    }


def accumulate_series(q_err: np.ndarray, tau_cmd: np.ndarray, tau_applied: np.ndarray,
                      limit: np.ndarray, k_final: int, k_after: int) -> np.ndarray:
    """The accumulator row of one member from whole series (T, n): equal to `accumulate`
    called for k = 0 … T−1 (vectorised over time; a test holds the two together)."""
    n = q_err.shape[1]
    acc = new_accumulators(1, n)[0]
    err = np.max(np.abs(q_err), axis=1)
    above = np.flatnonzero(err >= SETTLE_TOLERANCE_RAD)
    acc[LAST_ABOVE] = above[-1] if above.size else -1
    acc[SUM_SQ] = np.sum(q_err * q_err)
    acc[FINAL] = max(0.0, float(err[k_final:].max(initial=0.0)))
    acc[AFTER] = max(0.0, float(err[k_after:].max(initial=0.0)))
    acc[SATURATED] = np.count_nonzero(np.any(np.abs(tau_cmd) > limit, axis=1))
    acc[SAMPLES] = err.size
    acc[PEAK_CMD:PEAK_CMD + n] = np.abs(tau_cmd).max(axis=0, initial=0.0)
    acc[PEAK_CMD + n:] = np.abs(tau_applied).max(axis=0, initial=0.0)
    return acc


def compute_metrics(result) -> dict:
    """The summary of a `SimResult`, JSON-ready: the metrics above from its (logged) arrays,
    plus status, message, θ true and final θ̂, and the wall time.

    The samples are the logged ones; a diverged run's last row (its non-finite or out-of-bound
    state, torques NaN) is left out of the accumulators, as it is in the loops.
    """
    t = np.asarray(result.t, float)
    ok = result.status == "ok"
    rows = t.size if ok or t.size < 2 else t.size - 1
    q_err = np.asarray(result.tracking_error, float)[:rows]
    limit = np.asarray(result.torque_limit, float)
    k_final, k_after = window_starts(t[:rows])
    acc = accumulate_series(q_err, np.asarray(result.tau_cmd, float)[:rows],
                            np.asarray(result.tau_applied, float)[:rows], limit, k_final, k_after)
    out = {"status": result.status, "message": result.message}
    out.update(metrics_from_accumulators(acc, t[:rows], rows - 1, ok, limit))
    out.update({"theta_true": np.asarray(result.theta_true).tolist(),
                "theta_hat_final": (result.theta_hat[-1].tolist() if result.theta_hat.size
                                    else []),
                "wall_time_s": result.wall_time_s})
    return out
