"""Figures of a run (matplotlib, Agg backend): tracking, error, parameter estimates, torques.

This is the only module, with `viz.comparison` and `viz.animation`, that imports a presentation
library; it is imported lazily by the CLI. The figures are laid out for 1 to 7+ joints: one
small panel per joint (two columns from 4 joints on, shared time axis), legends outside the
data area, and parameter estimates as small multiples (p ≤ `SMALL_MULTIPLES_MAX`) or as
normalised errors (larger p).
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from ..results.metrics import SATURATED_FRACTION, SATURATED_TIME, SETTLING_TIME  # noqa: E402
from ..results.sim_result import SimResult  # noqa: E402
from ..results.storage import SETTLE_TOLERANCE_RAD, compute_metrics  # noqa: E402
from .figure_workers import FIGURE_NAMES, SMALL_MULTIPLES_MAX  # noqa: E402

REPRESENTATIVE_TRACES = 4
"""Parameters whose normalised error changed most (the most excited) drawn as lines when p is
large."""
RELATIVE_FLOOR = 0.01
"""Normalised parameter error (θ̂_k − θ_k)/max(|θ_k|, floor): floor = this × max_k |θ_k|."""
CLIP_SPAN_MIN_FRACTION = 0.01
"""Clipped intervals are drawn at least this fraction of the time axis wide (visible)."""
CLIP_COLOUR = "tab:red"
LIMIT_COLOUR = "k"


# --- layout helpers -------------------------------------------------------------------------

def joint_units(r: SimResult) -> list[tuple[str, str]]:
    """(position unit, effort unit) of every joint (`results.export.joint_units`)."""
    from ..results.export import joint_units as units
    return units(r)


def joint_grid(n: int, title: str, row_height: float = 1.7, width: float | None = None):
    """A figure with one panel per joint and a shared time axis.

    One column up to 3 joints, two columns from 4 joints on; unused panels are removed and
    every column's lowest panel carries the "time [s]" label. `row_height` and `width` are
    in inches (width defaults to 8 for one column, 12 for two). Returns (fig, list of n axes).
    """
    ncols = 1 if n <= 3 else 2
    nrows = math.ceil(n / ncols)
    width = width or (8.0 if ncols == 1 else 12.0)
    fig, grid = plt.subplots(nrows, ncols, figsize=(width, row_height * nrows + 1.3),
                             sharex=True, squeeze=False, layout="constrained")
    axes = [grid[i // ncols, i % ncols] for i in range(n)]
    for k in range(n, nrows * ncols):
        fig.delaxes(grid[k // ncols, k % ncols])
    for c in range(ncols):
        col = [axes[i] for i in range(n) if i % ncols == c]
        if col:
            col[-1].set_xlabel("time [s]")
            col[-1].xaxis.set_tick_params(labelbottom=True)
    fig.suptitle(title)
    return fig, axes


def _figure_legend(fig, handles, labels=None, ncol: int | None = None) -> None:
    """One figure legend below the panels (outside every axes' data area)."""
    labels = labels if labels is not None else [h.get_label() for h in handles]
    fig.legend(handles, labels, loc="outside lower center", ncol=ncol or min(len(handles), 4),
               fontsize="small", frameon=False)


def clipped_intervals(t: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """Time intervals (s) in which `mask` is true; each sample counts for one step dt."""
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        return []
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return [(float(t[a]), float(t[b]) + dt) for a, b in zip(starts, stops)]


def _shade_intervals(ax, intervals: list[tuple[float, float]], span: float) -> None:
    """Shade `intervals` (s) on `ax`, each widened to at least CLIP_SPAN_MIN_FRACTION of
    `span` (s); intervals that then overlap are drawn as one."""
    wmin = CLIP_SPAN_MIN_FRACTION * span
    merged: list[list[float]] = []
    for a, b in intervals:
        if b - a < wmin:
            mid = 0.5 * (a + b)
            a, b = mid - wmin / 2, mid + wmin / 2
        if merged and a <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    for a, b in merged:
        ax.axvspan(a, b, color=CLIP_COLOUR, alpha=0.25, lw=0, zorder=0)
    if merged:                     # a marker above each interval, in case the span is thin
        mids = [0.5 * (a + b) for a, b in merged]
        ax.plot(mids, [0.96] * len(mids), "v", color=CLIP_COLOUR, ms=6, clip_on=False,
                transform=ax.get_xaxis_transform(), zorder=5)


# --- figures --------------------------------------------------------------------------------

def plot_tracking(r: SimResult):
    """Desired vs actual position of each joint (rad, or m for prismatic joints)."""
    n = r.q.shape[1]
    units = joint_units(r)
    fig, axes = joint_grid(n, "Joint tracking")
    for i, ax in enumerate(axes):
        ax.plot(r.t, r.q[:, i], color="tab:blue", lw=1.6, label="actual $q$")
        ax.plot(r.t, r.q_desired[:, i], "k--", lw=1.0, label="desired $q_d$")  # on top
        ax.set_ylabel(f"{_name(r, i)}\n[{units[i][0]}]", fontsize="small")
        ax.grid(alpha=0.3)
    _figure_legend(fig, axes[0].get_lines())
    return fig


def plot_tracking_error(r: SimResult):
    """q̃ per joint, linear and log scale, with the 1e-3 rad threshold and the settling time."""
    err = r.tracking_error
    n = err.shape[1]
    fig, (lin, lg) = plt.subplots(2, 1, figsize=(9, 6), sharex=True, layout="constrained")
    palette = colours(n)
    tol = tolerance_text()
    for i in range(n):
        lin.plot(r.t, err[:, i], lw=1.0, color=palette[i], label=_name(r, i))
        lg.semilogy(r.t, np.maximum(np.abs(err[:, i]), 1e-12), lw=1.0, color=palette[i])
    for ax in (lin, lg):
        ax.grid(alpha=0.3, which="both")
    for s in (1, -1):
        lin.axhline(s * SETTLE_TOLERANCE_RAD, color="r", ls="--", lw=0.8)
    threshold = lg.axhline(SETTLE_TOLERANCE_RAD, color="r", ls="--", lw=1,
                           label=f"threshold {tol}")
    settling = compute_metrics(r)[SETTLING_TIME.key]
    if settling is None:
        marker = Line2D([], [], color="none", label="not settled")
        status = "not settled"
    else:
        label = f"settled t = {settling:.2f} s"
        for ax in (lin, lg):
            marker = ax.axvline(settling, color="k", ls=":", lw=1.4, label=label)
        lg.annotate(label, xy=(settling, 1.0), xycoords=("data", "axes fraction"),
                    xytext=(3, -3), textcoords="offset points", ha="left", va="top",
                    fontsize="small")
        status = label
    lin.set_ylabel(r"$\tilde q$ [rad]")
    lg.set_ylabel(r"$|\tilde q|$ [rad]")
    lg.set_xlabel("time [s]")
    lg.set_ylim(bottom=max(1e-7, float(np.nanmin(np.abs(err))) + 1e-12))
    handles = list(lin.get_lines()[:n]) + [threshold, marker]
    fig.legend(handles, [h.get_label() for h in handles], loc="outside right upper",
               fontsize="small", title=r"$\tilde q = q_d - q$", title_fontsize="small")
    fig.suptitle(f"Tracking error: {status} (settling time: the last time "
                 rf"$\mathrm{{max}}_i\,|\tilde q_i| \geq$ {tol})", fontsize="medium")
    return fig


def plot_parameters(r: SimResult):
    """θ̂(t) against the true θ: small multiples up to SMALL_MULTIPLES_MAX parameters,
    normalised errors beyond."""
    p = r.theta_hat.shape[1]
    if p == 0:
        fig, ax = plt.subplots(figsize=(8, 2.5), layout="constrained")
        ax.text(0.5, 0.5, "no parameter estimates (non-adaptive controller)", ha="center",
                va="center", transform=ax.transAxes)
        ax.set_axis_off()
        return fig
    if p <= SMALL_MULTIPLES_MAX:
        return _parameters_small_multiples(r)
    return _parameters_normalised(r)


def _theta_true(r: SimResult) -> np.ndarray:
    """The true θ padded with NaN to the estimate's length."""
    p = r.theta_hat.shape[1]
    out = np.full(p, np.nan)
    m = min(p, r.theta_true.size)
    out[:m] = r.theta_true[:m]
    return out


def _parameters_small_multiples(r: SimResult):
    p = r.theta_hat.shape[1]
    theta = _theta_true(r)
    ncols = min(p, 4 if p > 6 else 3)
    nrows = math.ceil(p / ncols)
    fig, grid = plt.subplots(nrows, ncols, figsize=(3.2 * ncols + 0.6, 2.0 * nrows + 1.2),
                             sharex=True, squeeze=False, layout="constrained")
    axes = [grid[k // ncols, k % ncols] for k in range(p)]
    for k in range(p, nrows * ncols):
        fig.delaxes(grid[k // ncols, k % ncols])
    for k, ax in enumerate(axes):
        ax.plot(r.t, r.theta_hat[:, k], color="tab:blue", lw=1.2)
        title = rf"$\hat\theta_{{{k + 1}}}$"
        if np.isfinite(theta[k]):
            ax.axhline(theta[k], color="tab:blue", ls="--", lw=1.0, alpha=0.8)
            title += rf"  (true $\theta_{{{k + 1}}}$ = {theta[k]:.4g})"
        ax.set_title(title, fontsize="small")
        ax.tick_params(labelsize="small")
        ax.grid(alpha=0.3)
    for c in range(ncols):
        col = [axes[k] for k in range(p) if k % ncols == c]
        col[-1].set_xlabel("time [s]")
        col[-1].xaxis.set_tick_params(labelbottom=True)
    handles = [Line2D([], [], color="tab:blue", lw=1.2, label=r"estimate $\hat\theta_k(t)$"),
               Line2D([], [], color="tab:blue", ls="--", lw=1.0, label=r"true $\theta_k$")]
    _figure_legend(fig, handles)
    fig.suptitle("Parameter estimates (one panel per parameter, units of the regressor)")
    return fig


def normalised_parameter_error(r: SimResult) -> tuple[np.ndarray, float]:
    """(θ̂_k(t) − θ_k)/max(|θ_k|, floor) (N, p) and the floor (RELATIVE_FLOOR × max |θ|)."""
    theta = _theta_true(r)
    finite = theta[np.isfinite(theta)]
    floor = RELATIVE_FLOOR * float(np.abs(finite).max()) if finite.size else 1.0
    floor = floor if floor > 0 else 1.0
    return (r.theta_hat - theta) / np.maximum(np.abs(theta), floor), floor


def _parameters_normalised(r: SimResult):
    p = r.theta_hat.shape[1]
    theta = _theta_true(r)
    ok = np.isfinite(theta)
    rel, floor = normalised_parameter_error(r)
    fig, (top, mid, heat) = plt.subplots(
        3, 1, figsize=(10, 8.5), sharex=True, layout="constrained",
        gridspec_kw={"height_ratios": [1, 1, 1.6]})
    norm = np.linalg.norm(r.theta_hat[:, ok] - theta[ok], axis=1) / max(
        float(np.linalg.norm(theta[ok])), 1e-12)
    top.plot(r.t, norm, color="k", lw=1.2)
    top.set_ylabel(r"$\|\hat\theta - \theta\| / \|\theta\|$")
    top.set_ylim(bottom=0)
    top.set_title(rf"All {p} parameters: relative error (final {norm[-1]:.3g})",
                  fontsize="small")
    top.grid(alpha=0.3)

    moved = np.nan_to_num(np.nanmax(rel, axis=0) - np.nanmin(rel, axis=0), nan=-np.inf)
    picked = np.argsort(moved)[::-1][:min(REPRESENTATIVE_TRACES, p)]
    palette = colours(len(picked))
    for c, k in zip(palette, picked):
        mid.plot(r.t, rel[:, k], color=c, lw=1.1, label=rf"$\theta_{{{k + 1}}}$")
    mid.axhline(0, color="0.4", lw=0.8)
    mid.set_ylabel("normalised error")
    mid.set_title(f"The {len(picked)} parameters whose normalised error changed most "
                  "(0 = true value)", fontsize="small")
    mid.grid(alpha=0.3)
    mid.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", frameon=False)

    stride = max(1, len(r.t) // 1000)
    data = rel[::stride].T
    vmax = float(np.nanpercentile(np.abs(data), 99)) if np.isfinite(data).any() else 1.0
    vmax = max(vmax, 1e-3)
    im = heat.imshow(data, aspect="auto", origin="lower", cmap="RdBu_r", vmin=-vmax,
                     vmax=vmax, interpolation="nearest",
                     extent=(r.t[0], r.t[-1], 0.5, p + 0.5))
    heat.set_ylabel("parameter index k")
    heat.set_xlabel("time [s]")
    heat.set_title(rf"$(\hat\theta_k - \theta_k) / \max(|\theta_k|, {floor:.3g})$ "
                   f"(floor = {RELATIVE_FLOOR:g} · max|θ|; colour clipped at ±{vmax:.2g})",
                   fontsize="small")
    fig.colorbar(im, ax=heat, label="normalised error", shrink=0.9)
    fig.suptitle(f"Parameter estimates ({p} parameters: normalised errors)")
    return fig


def plot_torques(r: SimResult):
    """Commanded and applied torque per joint (N·m, N for prismatic joints) with ±τ_max and
    the intervals in which the command was clipped (|τ_cmd| > τ_max) shaded."""
    n = r.q.shape[1]
    units = joint_units(r)
    m = compute_metrics(r)
    span = float(r.t[-1] - r.t[0]) if len(r.t) > 1 else 1.0
    title = "Joint torques"
    if m[SATURATED_TIME.key] > 0:
        title += (f": command clipped {m[SATURATED_TIME.key]:.3f} s "
                  f"({100 * m[SATURATED_FRACTION.key]:.2f} % of the run, shaded)")
    fig, axes = joint_grid(n, title)
    clip_total = 0.0
    for i, ax in enumerate(axes):
        lim = float(r.torque_limit[i])
        cmd, app = r.tau_cmd[:, i], r.tau_applied[:, i]
        ax.plot(r.t, cmd, lw=1.4, color="0.65", label="commanded")
        ax.plot(r.t, app, lw=1.0, color="tab:blue", label="applied")
        for s in (1, -1):
            ax.axhline(s * lim, color=LIMIT_COLOUR, ls="--", lw=1.0,
                       label=r"limit $\pm\tau_{max}$" if s == 1 else None)
        clipped = clipped_intervals(r.t, np.abs(cmd) > lim)
        _shade_intervals(ax, clipped, span)
        clip_total += sum(b - a for a, b in clipped)
        both = np.concatenate([cmd, app])
        both = both[np.isfinite(both)]
        peak = float(np.abs(both).max()) if both.size else 0.0
        unit = units[i][1]
        note = (rf"peak {peak:.3g} {unit} = {_percent(peak / lim)} of $\tau_{{max}}$ = {lim:g} "
                f"{unit}") if lim > 0 else f"peak {peak:.3g} {unit}"
        if clipped:
            note += f"; clipped {sum(b - a for a, b in clipped):.3f} s (shaded)"
        if both.size and peak < 0.5 * lim:  # the limits would flatten the curve: zoom in
            note += "; limits off scale"
            lo, hi = min(0.0, float(both.min())), max(0.0, float(both.max()))
            pad = 0.08 * max(hi - lo, 1e-9)
            ax.set_ylim(lo - pad, hi + pad)
        else:
            half = max(1.12 * lim, 1.05 * peak)
            ax.set_ylim(-half, half)
        ax.set_title(note, fontsize="x-small", loc="left")
        ax.set_ylabel(f"{_name(r, i)}\n[{unit}]", fontsize="small")
        ax.grid(alpha=0.3)
    handles = list(axes[0].get_lines()[:3])
    if clip_total > 0:
        handles.append(Patch(color=CLIP_COLOUR, alpha=0.25,
                             label=r"clipped: $|\tau_{cmd}| > \tau_{max}$ (shaded, widened "
                                   "to be visible)"))
    _figure_legend(fig, handles)
    return fig


def save_figures(r: SimResult, folder: Path) -> list[Path]:
    """Write the four standard figures into `folder` (PNG, 120 dpi), in this process
    (`viz.figure_workers.FigureWorkers` draws them in forked workers)."""
    return [save_figure(r, folder, name) for name in FIGURE_NAMES]


def save_figure(r: SimResult, folder: Path, name: str) -> Path:
    """Write the figure `name` (one of `FIGURE_NAMES`) of `r` into `folder` (PNG, 120 dpi)."""
    draw = dict(zip(FIGURE_NAMES, (plot_tracking, plot_tracking_error, plot_parameters,
                                   plot_torques)))[name]
    fig = draw(r)
    path = Path(folder) / name
    _save_laid_out(fig, path, dpi=120)
    plt.close(fig)
    return path


def _save_laid_out(fig, path: Path, dpi: float) -> None:
    """``fig.savefig(path, dpi=dpi)``, byte for byte, without its first pass: savefig draws
    a figure with a layout engine twice (once, output discarded, to lay it out); here the
    layout runs alone at the final dpi and the figure is drawn once (≈ 6 % less CPU)."""
    engine = fig.get_layout_engine()
    if engine is not None:
        fig.set_dpi(dpi)
        engine.execute(fig)
        fig.set_layout_engine("none")
    fig.savefig(path, dpi=dpi)


def warm_up() -> None:
    """Load what the first figure of a process otherwise loads while drawing (fonts, the
    mathtext parser), e.g. in a worker waiting for its result; writes nothing."""
    import io

    fig, ax = plt.subplots(figsize=(2, 1), layout="constrained")
    ax.set_title(r"$\hat\theta_1$ $\tilde q$", fontsize="small")
    ax.set_xlabel("time [s]")
    fig.savefig(io.BytesIO(), dpi=120)
    plt.close(fig)


def _name(r: SimResult, i: int) -> str:
    return r.joint_names[i] if i < len(r.joint_names) else f"joint {i + 1}"


def _percent(fraction: float) -> str:
    """A fraction as "68 %" (two significant digits below 10 %)."""
    pct = 100 * fraction
    return f"{pct:.0f} %" if pct >= 10 else f"{pct:.2g} %"


def tolerance_text() -> str:
    """The settling threshold as "1e-3 rad"."""
    mantissa, exponent = f"{SETTLE_TOLERANCE_RAD:.0e}".split("e")
    return f"{mantissa}e{int(exponent)} rad"


def colours(n: int) -> list:
    """n distinguishable colours: tab10 up to 10, tab20 beyond (cycled)."""
    cmap = plt.get_cmap("tab10" if n <= 10 else "tab20")
    return [cmap(k % cmap.N) for k in range(n)]
