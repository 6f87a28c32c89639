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
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from ..results.metrics import FINAL_ERROR, SATURATED_TIME  # noqa: E402
from ..results.storage import SETTLE_TOLERANCE_RAD, load_result  # noqa: E402
from .plots import colours, joint_grid, joint_units, tolerance_text  # noqa: E402

COMPARISON_FIGURES = ("error_envelopes.png", "torque_vs_limit.png", "theta_convergence.png")
MAX_CURVES = 12
"""More groups than this are summarised by a bar chart of final errors instead."""
ENVELOPE_WINDOW_FRACTION = 0.01
"""`plot_torque_vs_limit` draws max |τ| over sliding windows of this fraction of the run."""
CHATTER_TV_RATIO = 30.0
"""A controller chatters on a joint when the total variation of its |τ| is this many times
that of its sliding-window envelope (smooth controllers: ≈ 1–10, the PD baselines: ≈ 60–140);
its raw |τ| is then drawn faintly underneath the envelopes."""


def _groups(rows: list[dict]) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = {}
    for r in rows:
        name = r["label"] if str(r["point"]) == "0" and not _has_sweep(rows) else \
            f"{r['label']} @{r['point']}"
        out.setdefault(name, []).append(r)
    return out


def _has_sweep(rows) -> bool:
    return len({str(r["point"]) for r in rows}) > 1


def _band(ax, t, values, label, color, log=False) -> bool:
    """Median line and min–max band of `values` (runs × time); True when a band was drawn."""
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)     # all-NaN columns after divergence
        med, lo, hi = (np.nanmedian(values, axis=0), np.nanmin(values, axis=0),
                       np.nanmax(values, axis=0))
    plot = ax.semilogy if log else ax.plot
    plot(t, med, lw=1.1, color=color, label=label)
    if values.shape[0] > 1:
        ax.fill_between(t, lo, hi, color=color, alpha=0.2, lw=0)
        return True
    return False


def _band_legend(ax, groups: dict[str, list[dict]], banded: bool, **kwargs) -> None:
    """Legend outside the axes (right), with an entry that says what the shaded bands are."""
    handles, labels = ax.get_legend_handles_labels()
    if banded:
        sizes = sorted({len(g) for g in groups.values()})
        n = f"{sizes[0]}" if len(sizes) == 1 else f"{sizes[0]}–{sizes[-1]}"
        handles.append(Patch(color="0.5", alpha=0.3, lw=0))
        labels.append(f"shaded: min–max over {n} runs\n(line: median)")
    ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7,
              frameon=False, **kwargs)


def _runs_caption(groups: dict[str, list[dict]]) -> str:
    """" (median and min–max over N runs per controller)" for Monte Carlo groups, else ""."""
    sizes = sorted({len(g) for g in groups.values()})
    if sizes[-1] <= 1:
        return " (one run per controller)"
    n = f"{sizes[0]}" if len(sizes) == 1 else f"{sizes[0]}–{sizes[-1]}"
    return f": median (line) and min–max (band) over {n} runs per controller"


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
    fig, ax = plt.subplots(figsize=(10, 5), layout="constrained")
    colors = colours(len(groups))
    low = np.inf
    banded = False
    for k, (name, group) in enumerate(groups.items()):
        results, longest = _load(group)
        t = longest.t
        err = _padded([np.abs(r.tracking_error).max(axis=1) for r in results], len(t))
        banded |= _band(ax, t, np.maximum(err, 1e-12), name, colors[k], log=True)
        later = err[:, t >= 0.05 * t[-1]]
        if later.size and np.isfinite(later).any():
            low = min(low, float(np.nanmin(np.median(later, axis=0))))
    if np.isfinite(low):          # the start on the trajectory (q̃ = 0) would squash the scale
        ax.set_ylim(bottom=max(0.3 * low, 1e-12))
    ax.axhline(SETTLE_TOLERANCE_RAD, color="k", ls="--", lw=0.8,
               label=f"threshold {tolerance_text()}")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(r"$\mathrm{max}_i\, |\tilde q_i|$ [rad]")
    ax.grid(alpha=0.3, which="both")
    _band_legend(ax, groups, banded)
    ax.set_title("Tracking-error envelopes" + _runs_caption(groups), fontsize="medium")
    return fig


def rolling_max(x: np.ndarray, window: int) -> np.ndarray:
    """max of `x` (time first) over the centred window of `window` samples; NaN stays NaN
    where the whole window is NaN."""
    window = max(1, int(window))
    filled = np.where(np.isnan(x), -np.inf, x)
    half = window // 2
    pad = [(half, window - 1 - half)] + [(0, 0)] * (x.ndim - 1)
    padded = np.pad(filled, pad, constant_values=-np.inf)
    out = np.lib.stride_tricks.sliding_window_view(padded, window, axis=0).max(axis=-1)
    return np.where(np.isneginf(out), np.nan, out)


def plot_torque_vs_limit(groups: dict[str, list[dict]]):
    """|τ_applied,i(t)| / τ_i^max per joint and controller (max over samples), drawn as the
    max over sliding windows so that chattering controllers do not hide the others; their raw
    signal is drawn faintly underneath. The limit is the 100 % line."""
    first = load_result(Path(next(iter(groups.values()))[0]["folder"]))
    nj = first.q.shape[1]
    units = joint_units(first)
    limits = np.asarray(first.torque_limit, dtype=float)
    span = float(first.t[-1] - first.t[0]) if len(first.t) > 1 else 1.0
    dt = float(np.median(np.diff(first.t))) if len(first.t) > 1 else 1.0
    window = max(5, round(ENVELOPE_WINDOW_FRACTION * span / dt))
    many = max(len(g) for g in groups.values()) > 1
    fig, axes = joint_grid(nj, "Applied torque against the limit: max |τ| over sliding "
                               f"{window * dt:.2g} s windows"
                           + (", max over runs" if many else ""), row_height=2.2,
                           width=10.0)
    colors = colours(len(groups))
    curves = []
    for k, (name, group) in enumerate(groups.items()):
        results, longest = _load(group)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            tau = np.nanmax(_padded([np.abs(r.tau_applied) for r in results], len(longest.t)),
                            axis=0)
        own = np.asarray(longest.torque_limit, dtype=float)     # each run's own limits
        frac = 100 * tau / np.where(own > 0, own, np.nan)
        env = rolling_max(frac, window)
        chatter = (np.nansum(np.abs(np.diff(frac, axis=0)), axis=0)
                   > CHATTER_TV_RATIO * np.nansum(np.abs(np.diff(env, axis=0)), axis=0))
        label = name + _clipped_text([_num(r.get(SATURATED_TIME.key)) for r in group])
        curves.append((float(np.nanmean(env)), k, label, longest.t, frac, env, chatter))
    # The busiest controllers first, so that the quieter ones are drawn on top of them.
    curves.sort(key=lambda c: -c[0] if np.isfinite(c[0]) else 0.0)
    any_chatter = False
    for rank, (_, k, _label, t, frac, env, chatter) in enumerate(curves):
        for i, ax in enumerate(axes):
            if chatter[i]:
                ax.plot(t, frac[:, i], lw=0.3, alpha=0.15, color=colors[k], zorder=1)
                any_chatter = True
            ax.plot(t, env[:, i], lw=1.2, color=colors[k], zorder=2 + rank)
    for i, ax in enumerate(axes):
        peak = max((float(np.nanmax(c[5][:, i])) for c in curves
                    if np.isfinite(c[5][:, i]).any()), default=0.0)
        limit_text = f" limit {limits[i]:g} {units[i][1]}"
        if peak >= 50:
            ax.axhline(100, color="k", lw=1.8, zorder=50)
            ax.text(1.0, 100, limit_text, transform=ax.get_yaxis_transform(), va="center",
                    ha="left", fontsize=7, clip_on=False)
            ax.set_ylim(0, max(112.0, 1.05 * peak))
        else:                      # far below the limit: zoom in, say where the limit is
            ax.set_ylim(0, max(1.15 * peak, 1e-6))
            ax.text(1.0, 1.0, limit_text + "\n (100 %, off scale)", va="top", ha="left",
                    fontsize=7, transform=ax.transAxes, clip_on=False)
        name = first.joint_names[i] if i < len(first.joint_names) else f"joint {i + 1}"
        ax.set_ylabel(f"{name}\n" + r"$|\tau| / \tau_{max}$ [%]", fontsize=8)
        ax.set_xlim(first.t[0], first.t[0] + span)
        ax.grid(alpha=0.3)
    by_group = sorted((k, label) for _, k, label, *_ in curves)
    handles = [Line2D([], [], color=colors[k], lw=1.2) for k, _ in by_group]
    labels = [label for _, label in by_group]
    handles.append(Line2D([], [], color="k", lw=1.8))
    labels.append(r"limit $\tau_{max}$ (100 %)")
    if any_chatter:
        handles.append(Line2D([], [], color="0.4", lw=0.6, alpha=0.5))
        labels.append("faint: raw |τ| of a chattering controller")
    fig.legend(handles, labels, loc="outside lower center", ncol=3, fontsize=7, frameon=False)
    return fig


def plot_theta_convergence(groups: dict[str, list[dict]]):
    """‖θ̂(t) − θ‖/‖θ‖ of the adaptive controllers (median and band over samples)."""
    fig, ax = plt.subplots(figsize=(10, 4.5), layout="constrained")
    colors = colours(len(groups))
    drawn = 0
    banded = False
    for k, (name, group) in enumerate(groups.items()):
        results, longest = _load(group)
        if not results[0].theta_hat.size:
            continue
        rel = _padded([np.linalg.norm(r.theta_hat - r.theta_true, axis=1)
                       / max(np.linalg.norm(r.theta_true), 1e-12) for r in results], len(longest.t))
        banded |= _band(ax, longest.t, np.maximum(rel, 1e-12), name, colors[k], log=True)
        drawn += 1
    if not drawn:
        ax.text(0.5, 0.5, "no adaptive controller in this experiment", ha="center",
                transform=ax.transAxes)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(r"$\|\hat\theta - \theta\| / \|\theta\|$")
    ax.grid(alpha=0.3, which="both")
    if drawn:
        _band_legend(ax, groups, banded)
    ax.set_title("Parameter-estimate convergence" + _runs_caption(groups), fontsize="medium")
    return fig


def plot_final_errors(rows: list[dict]):
    """Final error of every (grid point, controller), sorted: for sweeps with many points."""
    groups = _groups(rows)
    names = list(groups)
    med = np.array([np.median([float(r[FINAL_ERROR.key]) for r in groups[k]]) for k in names])
    order = np.argsort(med)
    fig, ax = plt.subplots(figsize=(9, max(3.0, 0.22 * len(names) + 1)), layout="constrained")
    ax.barh(np.arange(len(names)), med[order], color="tab:blue")
    ax.set_yticks(np.arange(len(names)), [names[i] for i in order], fontsize=6)
    ax.set_xscale("log")
    ax.set_xlabel("final error (median over samples) [rad]")
    ax.axvline(SETTLE_TOLERANCE_RAD, color="r", ls="--", lw=0.8)
    ax.grid(alpha=0.3, axis="x", which="both")
    return fig


def _clipped_text(seconds: list[float]) -> str:
    """" (clipped 0.52 s)", or with several runs " (clipped: median 0.00 s, max 0.01 s)"."""
    seconds = [x for x in seconds if np.isfinite(x)]
    if not seconds:
        return ""
    if len(seconds) == 1:
        return f" (clipped {seconds[0]:.2f} s)"
    return f" (clipped: median {np.median(seconds):.2f} s, max {max(seconds):.2f} s)"


def _num(x) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return float("nan")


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
