"""Figures of a run (matplotlib, Agg backend): tracking, error, parameter estimates, torques.

This is the only module, with `animation`, that imports a presentation library; it is
imported lazily by the CLI.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .results import SETTLE_TOLERANCE_RAD, SimResult  # noqa: E402

FIGURE_NAMES = ("tracking.png", "tracking_error.png", "parameters.png", "torques.png")


def plot_tracking(r: SimResult):
    """Desired vs actual position of each joint, rad."""
    n = r.q.shape[1]
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.2 * n + 0.6), sharex=True, squeeze=False)
    for i, ax in enumerate(axes[:, 0]):
        ax.plot(r.t, r.q_desired[:, i], "k--", lw=1.2, label="desired $q_d$")
        ax.plot(r.t, r.q[:, i], lw=1.0, label="actual $q$")
        ax.set_ylabel(f"{_name(r, i)} [rad]")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right")
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle("Joint tracking")
    fig.tight_layout()
    return fig


def plot_tracking_error(r: SimResult):
    """q̃ per joint, linear and log scale, with the 1e-3 rad line."""
    fig, (lin, lg) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    err = r.tracking_error
    for i in range(err.shape[1]):
        lin.plot(r.t, err[:, i], lw=1.0, label=_name(r, i))
        lg.semilogy(r.t, np.maximum(np.abs(err[:, i]), 1e-12), lw=1.0, label=_name(r, i))
    for ax in (lin, lg):
        ax.grid(alpha=0.3, which="both")
    lg.axhline(SETTLE_TOLERANCE_RAD, color="r", ls="--", lw=1, label="1e-3 rad")
    lin.set_ylabel(r"$\tilde q$ [rad]")
    lg.set_ylabel(r"$|\tilde q|$ [rad]")
    lg.set_xlabel("time [s]")
    lg.set_ylim(bottom=max(1e-7, float(np.abs(err).min()) + 1e-12))
    lin.legend(loc="upper right")
    lg.legend(loc="upper right")
    fig.suptitle("Tracking error")
    fig.tight_layout()
    return fig


def plot_parameters(r: SimResult):
    """θ̂(t) against the true θ (dashed)."""
    p = r.theta_hat.shape[1]
    fig, ax = plt.subplots(figsize=(8, 4))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k in range(p):
        c = colors[k % len(colors)]
        ax.plot(r.t, r.theta_hat[:, k], color=c, lw=1.0, label=rf"$\hat\theta_{k + 1}$")
        if k < r.theta_true.size:
            ax.axhline(r.theta_true[k], color=c, ls="--", lw=0.8)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("parameter")
    ax.grid(alpha=0.3)
    if p:
        ax.legend(loc="upper right", ncol=min(p, 5), fontsize="small")
    ax.set_title("Parameter estimates (dashed: true values)")
    fig.tight_layout()
    return fig


def plot_torques(r: SimResult):
    """Commanded and applied torque per joint with the limits ±τ_max, N·m."""
    n = r.q.shape[1]
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.2 * n + 0.6), sharex=True, squeeze=False)
    for i, ax in enumerate(axes[:, 0]):
        ax.plot(r.t, r.tau_cmd[:, i], lw=1.0, color="0.6", label="commanded")
        ax.plot(r.t, r.tau_applied[:, i], lw=1.0, label="applied")
        for s in (1, -1):
            ax.axhline(s * r.torque_limit[i], color="r", ls="--", lw=0.8,
                       label="limit" if s == 1 else None)
        ax.set_ylabel(f"{_name(r, i)} [N·m]")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize="small")
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle("Joint torques")
    fig.tight_layout()
    return fig


def save_figures(r: SimResult, folder: Path) -> list[Path]:
    """Write the four standard figures into `folder` (PNG, 120 dpi)."""
    paths = []
    for name, fn in zip(FIGURE_NAMES, (plot_tracking, plot_tracking_error, plot_parameters,
                                       plot_torques)):
        fig = fn(r)
        path = Path(folder) / name
        fig.savefig(path, dpi=120)
        plt.close(fig)
        paths.append(path)
    return paths


def _name(r: SimResult, i: int) -> str:
    return r.joint_names[i] if i < len(r.joint_names) else f"joint {i + 1}"
