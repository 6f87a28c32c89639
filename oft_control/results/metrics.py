"""The summary metrics of a run, defined once (docs/theory.md §9).

numpy is imported inside the functions: the table (`METRICS`) is read by the command line,
which starts without numpy.

Both integration loops (numpy and compiled) and batches accumulate the same per-member
figures while they run, with one compiled per-sample function (`accumulators`); a saved result
computes them from its arrays (`compute_metrics`, vectorised over time), and
`metrics_from_accumulators` turns either into the summary.

* final error: max over joints of |q̃| over the last `FINAL_WINDOW_S` seconds, rad;
* settling time: the last time max_i |q̃_i| ≥ `SETTLE_TOLERANCE_RAD`; a run counts as settled
  only if the error then stays below the tolerance for at least the final window before the
  end (otherwise None, "not settled"), so a settled run always has a final error below it;
  a run shorter than the final window has no settling time (None, shown as n/a);
* max error after `AFTER_S` s, RMS error over all samples and joints, peak |τ_cmd| and
  |τ_applied| per joint, and the fraction (and time) of samples with any |τ_cmd,i| > τ_i^max.

Each figure of the summary is one `Metric` entry of `METRICS` (its key, unit, how it
accumulates, how `oft run` prints it, whether it is recomputed on load and whether it is a
column of an experiment's ``index.csv``); code elsewhere names a figure by its entry
(``summary[FINAL_ERROR.key]``), never by the key's string, and iterates `METRICS`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

SETTLE_TOLERANCE_RAD = 1e-3
"""Tracking-error threshold of the settling time, rad (printed as "1e-3 rad" in summaries)."""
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


def _vector(values, fmt: str | None = None) -> str:
    """(v₁, v₂, …): `fmt` for each value, else 1 decimal above 1 and 3 significant digits below."""
    def one(v):
        return fmt.format(v) if fmt else (f"{v:.1f}" if abs(v) >= 1 else f"{v:.3g}")
    return "(" + ", ".join(one(v) for v in values) + ")"


def _parameters(values) -> str:
    return _vector(values, "{:.3f}") if len(values) <= 8 else f"{len(values)} values"


def settle_text(settle: float | None, duration: float) -> str:
    """The settling time, s, or why there is none (a run shorter than the final window)."""
    if settle is not None:
        return f"{settle:.3f} s"
    if duration < FINAL_WINDOW_S * (1 - 1e-9):
        return f"n/a (the run is shorter than the {FINAL_WINDOW_S:g} s window)"
    return "not settled"


@dataclass(frozen=True)
class Metric:
    """One figure of a run's summary (a key of `compute_metrics`' dict)."""

    key: str
    """Key in the summary dict, ``summary.json`` and ``index.csv``."""
    unit: str
    """Unit of the value ('' when it has none), e.g. rad, s, N·m."""
    accumulates: str
    """How the figure is obtained from the samples, in words."""
    label: str = ""
    """Row name in `oft run`'s summary ('' when the figure is not a row of its own)."""
    show: Callable[[dict], str] | None = None
    """The row's text from the whole summary dict (with `label`)."""
    checked: bool = True
    """Recomputed from ``result.npz`` and compared when a result folder is reused."""
    index: bool = True
    """A column of an experiment's ``index.csv`` (per-joint lists written ';'-joined)."""
    per_joint: bool = False
    """A list with one value per joint."""


STATUS = Metric("status", "", "'ok', or why the run stopped (diverged, bound exceeded …)",
                "status", lambda m: m["status"] + (f" — {m['message']}" if m["message"] else ""))
FINAL_ERROR = Metric("final_error_rad", "rad",
                     f"max over joints and samples of |q̃| in the last {FINAL_WINDOW_S:g} s "
                     "(NaN for a diverged run)", f"final error (last {FINAL_WINDOW_S:g} s)",
                     lambda m: f"{m['final_error_rad']:.3e} rad")
SETTLING_TIME = Metric("settling_time_s", "s",
                       "last time max |q̃| ≥ SETTLE_TOLERANCE_RAD (None: not settled)",
                       "settling time (1e-3 rad)",
                       lambda m: settle_text(m["settling_time_s"], m["duration_s"]))
MAX_ERROR_AFTER = Metric("max_error_after_5s_rad", "rad",
                         f"max over joints of |q̃| for t ≥ {AFTER_S:g} s (None: shorter run)",
                         f"max error after {AFTER_S:g} s",
                         lambda m: "n/a" if m["max_error_after_5s_rad"] is None
                         else f"{m['max_error_after_5s_rad']:.3e} rad")
RMS_ERROR = Metric("rms_error_rad", "rad", "RMS of q̃ over all samples and joints")
PEAK_TORQUE_CMD = Metric("peak_torque_cmd_Nm", "N·m", "max |τ_cmd,i| over the samples",
                         "peak torque commanded",
                         lambda m: _vector(m["peak_torque_cmd_Nm"]) + " N·m", per_joint=True)
PEAK_TORQUE_APPLIED = Metric("peak_torque_applied_Nm", "N·m",
                             "max |τ_applied,i| over the samples", "peak torque applied",
                             lambda m: _vector(m["peak_torque_applied_Nm"]) + " N·m",
                             per_joint=True)
TORQUE_LIMIT = Metric("torque_limit_Nm", "N·m", "the bound τ_i^max of the plant",
                      "torque limit", lambda m: _vector(m["torque_limit_Nm"]) + " N·m",
                      per_joint=True)
SATURATED_TIME = Metric("saturated_time_s", "s", "saturated fraction × duration",
                        "time clipped", lambda m: f"{m['saturated_time_s']:.3f} s "
                        f"({100 * m['saturated_fraction']:.2f} %)")
SATURATED_FRACTION = Metric("saturated_fraction", "",
                            "fraction of samples with any |τ_cmd,i| > τ_i^max")
THETA_TRUE = Metric("theta_true", "", "the plant's true parameters θ", "θ true",
                    lambda m: _parameters(m["theta_true"]), index=False)
THETA_HAT_FINAL = Metric("theta_hat_final", "", "the estimate θ̂ at the last sample", "θ̂ final",
                         lambda m: _parameters(m["theta_hat_final"]), index=False)
DURATION = Metric("duration_s", "s", "time of the last accumulated sample", index=False)
WALL_TIME = Metric("wall_time_s", "s", "wall time of the simulation", checked=False)
MESSAGE = Metric("message", "", "why the run stopped ('' when it ran to the end)",
                 checked=False)

METRICS: tuple[Metric, ...] = (STATUS, FINAL_ERROR, SETTLING_TIME, MAX_ERROR_AFTER, RMS_ERROR,
                               PEAK_TORQUE_CMD, PEAK_TORQUE_APPLIED, TORQUE_LIMIT,
                               SATURATED_TIME, SATURATED_FRACTION, THETA_TRUE, THETA_HAT_FINAL,
                               DURATION, WALL_TIME, MESSAGE)
"""Every figure of a run's summary, in the order `oft run` prints them and ``index.csv``
writes them."""
CHECKED_FIELDS = tuple(m.key for m in METRICS if m.checked)
"""Summary fields recomputed from the arrays and compared when a result folder is reused."""


def summary_rows(summary: dict) -> list[tuple[str, str]]:
    """(label, text) of every printed figure of a summary, in `METRICS` order."""
    return [(m.label, m.show(summary)) for m in METRICS if m.label and m.show is not None]


def index_cells(summary: dict) -> dict:
    """The ``index.csv`` cells of a summary: per-joint lists ';'-joined."""
    def cell(metric: Metric):
        value = summary[metric.key]
        return ";".join(f"{float(v):.6g}" for v in value) if metric.per_joint else value
    return {m.key: cell(m) for m in METRICS if m.index}


def new_accumulators(members: int, n: int) -> np.ndarray:
    """Zeroed accumulator rows (B, 6 + 2n), with 'last step above the tolerance' = −1."""
    import numpy as np
    acc = np.zeros((members, PEAK_CMD + 2 * n))
    acc[:, LAST_ABOVE] = -1
    return acc


def window_starts(step_times: np.ndarray) -> tuple[int, int]:
    """(first index inside the final window, first index with t ≥ AFTER_S) of a time grid."""
    import numpy as np
    t = np.asarray(step_times, float)
    final = int(np.flatnonzero(t >= t[-1] - FINAL_WINDOW_S)[0])
    after = np.flatnonzero(t >= AFTER_S)
    return final, int(after[0]) if after.size else t.size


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
    import numpy as np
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
    """The accumulator row of one member from whole series (T, n): equal to
    `accumulators.accumulate` called for k = 0 … T−1 (vectorised over time; a test holds the
    two together)."""
    import numpy as np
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
    import numpy as np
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
