"""Comparison figures of an experiment (matplotlib, Agg): tracking-error envelopes, applied
torque against the limit, and parameter-estimate convergence, one curve (or band) per
controller and grid point.

Like `plots`, this module imports matplotlib; it is imported lazily by `experiments`.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .results import SETTLE_TOLERANCE_RAD, load_result  # noqa: E402

COMPARISON_FIGURES = ("error_envelopes.png", "torque_vs_limit.png", "theta_convergence.png")
MAX_CURVES = 12
"""More groups than this are summarised by a bar chart of final errors instead."""


def _groups(rows: list[dict]) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = {}
    for r in rows:
        name = r["label"] if str(r["point"]) == "0" and not _has_sweep(rows) else \
            f"{r['label']} @{r['point']}"
        out.setdefault(name, []).append(r)
    return out


def _has_sweep(rows) -> bool:
    return len({str(r["point"]) for r in rows}) > 1


def _band(ax, t, values, label, color, log=False):
    """Median line and min–max band of `values` (runs × time)."""
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)     # all-NaN columns after divergence
        med, lo, hi = (np.nanmedian(values, axis=0), np.nanmin(values, axis=0),
                       np.nanmax(values, axis=0))
    plot = ax.semilogy if log else ax.plot
    plot(t, med, lw=1.1, color=color, label=label)
    if values.shape[0] > 1:
        ax.fill_between(t, lo, hi, color=color, alpha=0.2, lw=0)


_CACHE: dict[str, object] = {}


def _load(group):
    results = []
    for r in group:
        key = str(r["folder"])
        if key not in _CACHE:
            _CACHE[key] = load_result(Path(key))
        results.append(_CACHE[key])
    longest = max(results, key=lambda r: len(r.t))     # diverged runs stop early
    return results, longest


def _padded(arrays: list[np.ndarray], n: int) -> np.ndarray:
    """Stack per-run arrays (time first) into (runs, n, …), NaN after a run stopped."""
    out = np.full((len(arrays), n) + arrays[0].shape[1:], np.nan)
    for k, a in enumerate(arrays):
        out[k, :len(a)] = a
    return out


def plot_error_envelopes(groups: dict[str, list[dict]]):
    """max_i |q̃_i(t)| per controller (median and min–max over Monte Carlo samples), log scale."""
    fig, ax = plt.subplots(figsize=(9, 5))
    colors = plt.cm.tab10(np.linspace(0, 1, 10))
    low = np.inf
    for k, (name, group) in enumerate(groups.items()):
        results, longest = _load(group)
        t = longest.t
        err = _padded([np.abs(r.tracking_error).max(axis=1) for r in results], len(t))
        _band(ax, t, np.maximum(err, 1e-12), name, colors[k % 10], log=True)
        later = err[:, t >= 0.05 * t[-1]]
        if later.size and np.isfinite(later).any():
            low = min(low, float(np.nanmin(np.median(later, axis=0))))
    if np.isfinite(low):          # the start on the trajectory (q̃ = 0) would squash the scale
        ax.set_ylim(bottom=max(0.3 * low, 1e-12))
    ax.axhline(SETTLE_TOLERANCE_RAD, color="k", ls="--", lw=0.8, label="1e-3 rad")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(r"$\max_i |\tilde q_i|$ [rad]")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, ncol=2, loc="upper right")
    ax.set_title("Tracking-error envelopes")
    fig.tight_layout()
    return fig


def plot_torque_vs_limit(groups: dict[str, list[dict]]):
    """|τ_applied,i(t)| per joint and controller (max over samples) with the limit τ_i^max."""
    first = load_result(Path(next(iter(groups.values()))[0]["folder"]))
    nj = first.q.shape[1]
    fig, axes = plt.subplots(nj, 1, figsize=(9, 1.9 * nj + 0.8), sharex=True, squeeze=False)
    colors = plt.cm.tab10(np.linspace(0, 1, 10))
    for k, (name, group) in enumerate(groups.items()):
        results, longest = _load(group)
        tau = np.nanmax(_padded([np.abs(r.tau_applied) for r in results], len(longest.t)), axis=0)
        for i, ax in enumerate(axes[:, 0]):
            ax.plot(longest.t, tau[:, i], lw=0.7, color=colors[k % 10],
                    label=name if i == 0 else None)
    for i, ax in enumerate(axes[:, 0]):
        ax.axhline(first.torque_limit[i], color="r", ls="--", lw=1,
                   label="limit" if i == 0 else None)
        name = first.joint_names[i] if i < len(first.joint_names) else f"joint {i + 1}"
        ax.set_ylabel(f"|τ| {name} [N·m]", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, ncol=3, loc="upper right")
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle("Applied torque against the limit")
    fig.tight_layout()
    return fig


def plot_theta_convergence(groups: dict[str, list[dict]]):
    """‖θ̂(t) − θ‖/‖θ‖ of the adaptive controllers (median and band over samples)."""
    fig, ax = plt.subplots(figsize=(9, 4.5))
    colors = plt.cm.tab10(np.linspace(0, 1, 10))
    drawn = 0
    for k, (name, group) in enumerate(groups.items()):
        results, longest = _load(group)
        if not results[0].theta_hat.size:
            continue
        rel = _padded([np.linalg.norm(r.theta_hat - r.theta_true, axis=1)
                       / max(np.linalg.norm(r.theta_true), 1e-12) for r in results], len(longest.t))
        _band(ax, longest.t, np.maximum(rel, 1e-12), name, colors[k % 10], log=True)
        drawn += 1
    if not drawn:
        ax.text(0.5, 0.5, "no adaptive controller in this experiment", ha="center",
                transform=ax.transAxes)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(r"$\|\hat\theta - \theta\| / \|\theta\|$")
    ax.grid(alpha=0.3, which="both")
    if drawn:
        ax.legend(fontsize=7, loc="upper right")
    ax.set_title("Parameter-estimate convergence")
    fig.tight_layout()
    return fig


def plot_final_errors(rows: list[dict]):
    """Final error of every (grid point, controller), sorted: for sweeps with many points."""
    groups = _groups(rows)
    names = list(groups)
    med = np.array([np.median([float(r["final_error_rad"]) for r in groups[k]]) for k in names])
    order = np.argsort(med)
    fig, ax = plt.subplots(figsize=(9, max(3.0, 0.22 * len(names) + 1)))
    ax.barh(np.arange(len(names)), med[order], color="tab:blue")
    ax.set_yticks(np.arange(len(names)), [names[i] for i in order], fontsize=6)
    ax.set_xscale("log")
    ax.set_xlabel("final error (median over samples) [rad]")
    ax.axvline(SETTLE_TOLERANCE_RAD, color="r", ls="--", lw=0.8)
    ax.grid(alpha=0.3, axis="x", which="both")
    fig.tight_layout()
    return fig


def save_comparison_figures(folder: Path, rows: list[dict]) -> list[Path]:
    """Write the comparison figures of an experiment folder; return their paths."""
    folder = Path(folder)
    groups = _groups(rows)
    written = []
    if len(groups) > MAX_CURVES:
        makers = {"final_errors.png": lambda: plot_final_errors(rows)}
    else:
        makers = {"error_envelopes.png": lambda: plot_error_envelopes(groups),
                  "torque_vs_limit.png": lambda: plot_torque_vs_limit(groups),
                  "theta_convergence.png": lambda: plot_theta_convergence(groups)}
    for name, make in makers.items():
        fig = make()
        tmp = folder / f".{name}.tmp.png"
        fig.savefig(tmp, dpi=110)
        plt.close(fig)
        tmp.replace(folder / name)
        written.append(folder / name)
    _CACHE.clear()
    return written
