"""The compiled loop's memory layout, defined once: the slots of the int array `ci`, the
scalars, the work and log rows of the float buffer `f`, and a member's parameter vector."""

from __future__ import annotations

import numpy as np

CONFIG = ("n", "p", "nz", "members", "adaptive", "per_sample", "delay", "log_every", "steps",
          "noise_chunk", "k_final", "k_after", "ref", "ref_width", "par", "par_width", "work",
          "work_width", "noise", "log", "log_width", "log_steps", "log_rows", "metrics",
          "metrics_width", "keep_log", "streaming", "plant_input", "hold_reference",
          "friction", "friction_par")
"""Slots of the int array `ci` (sizes, flags and offsets into the float buffer `f`)."""
(N, P, NZ, B, ADAPTIVE, M, D, LOG_EVERY, STEPS, CHUNK, K_FINAL, K_AFTER, O_REF, WR, O_PAR,
 WP, O_W, WW, O_NOISE, O_LOG, WL, O_LOGK, R, O_MET, WM, KEEP_LOG, STREAMING, O_PL, HOLD_REF,
 FRICTION, O_FRIC) = range(len(CONFIG))
SCALARS = ("h", "error_bound", "quantization_step", "settle_tolerance")
"""f[0:4]: RK4 step (s), error bound (rad), encoder resolution (rad), settling tolerance (rad)."""
S_H, S_BOUND, S_QSTEP, S_TOL = range(len(SCALARS))

WORK_ROW = (("q", "n"), ("v", "n"), ("z", "nz"), ("zs", "nz"), ("tc", "n"), ("a", "3n"),
            ("zd", "4nz"), ("qm", "n"), ("hist", "(d+1)n"), ("e", "n"), ("tf", "n"), ("te", "n"),
            ("th", "p"), ("tx", "n"), ("alive", "1"), ("last", "1"), ("nrow", "1"))
"""Columns of one member's work row: state q, v, z; stage z; τ_cmd; stage accelerations a₁…a₃;
stage ż₁…ż₄; held reading; delay line; law temporaries (q̃, tanh ϑ, tanh σq̃, θ̂, scratch τ);
alive flag, last step, log rows used."""
(W_Q, W_V, W_Z, W_ZS, W_TC, W_A, W_ZD, W_QM, W_HIST, W_E, W_TF, W_TE, W_TH, W_TX, W_ALIVE,
 W_LAST, W_NROW) = range(len(WORK_ROW))
W_WIDTH = len(WORK_ROW)
WORK_OFFSETS = len(CONFIG)
"""ci[WORK_OFFSETS + W_*] is the column of that work-row entry; ci[WORK_OFFSETS + W_WIDTH] the
row width."""
LOG_ROW = (("q", "n"), ("v", "n"), ("z", "nz"), ("tau_cmd", "n"), ("tau_applied", "n"),
           ("q_meas", "n"))
"""Columns of one log row (the `plan.RawRun` arrays)."""


def _size(rule: str, n: int, nz: int, p: int, d: int) -> int:
    """Entries of one `WORK_ROW`/`LOG_ROW` rule: "n", "nz", "p", "1", "3n", "4nz", "(d+1)n"."""
    unit = {"n": n, "nz": nz, "p": max(p, 1), "1": 1}
    if rule.startswith("(d+1)"):
        return (d + 1) * unit[rule[5:]]
    if rule[0].isdigit() and rule != "1":
        return int(rule[0]) * unit[rule[1:]]
    return unit[rule]


def work_offsets(n: int, nz: int, p: int, d: int) -> np.ndarray:
    """Column offsets of `WORK_ROW` for sizes n, nz, p and delay d, then the row width."""
    sizes = [_size(rule, n, nz, p, d) for _, rule in WORK_ROW]
    return np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)


def log_offsets(n: int, nz: int) -> np.ndarray:
    """Column offsets of `LOG_ROW`, then the row width."""
    sizes = [_size(rule, n, nz, 0, 0) for _, rule in LOG_ROW]
    return np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)


def member_parameters(controller, limit: np.ndarray) -> np.ndarray:
    """The controller's `kernel_parameters` vector followed by τ_max (the kernel's layout)."""
    return np.concatenate([controller.kernel_parameters()["vector"], limit]).astype(float)
