"""Figures read well from 2 to 7 joints and for many parameters and controllers: one panel per
joint, legends outside the data, subscripts in braces, settling time and clipping marked."""

import numpy as np
import pytest

from oft_control.viz import comparison as comparison_plots
from oft_control.viz import plots
from oft_control.results.storage import SETTLE_TOLERANCE_RAD, compute_metrics, save_result
from oft_control.results.sim_result import SimResult


def synthetic(n: int = 2, p: int = 5, duration: float = 4.0, dt: float = 0.002,
              settle_at: float | None = 1.5, clip: tuple[float, float] | None = None,
              seed: int = 0) -> SimResult:
    """A fake run: q̃ = 0.05 rad until `settle_at` (then 1e-4 rad), torques well below the limit
    except a command of 1.5 τ_max on the last joint during `clip` (s)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration + dt / 2, dt)
    qd = np.sin(t)[:, None] * np.linspace(0.5, 1.0, n)
    err = np.full((t.size, n), 1e-4)
    if settle_at is None:
        err[:] = 0.05
    else:
        err[t < settle_at] = 0.05
    limit = np.linspace(150.0, 12.0, n)
    tau_cmd = 0.3 * limit * np.cos(t)[:, None]
    if clip is not None:
        tau_cmd[(t >= clip[0]) & (t < clip[1]), -1] = 1.5 * limit[-1]
    theta = rng.uniform(-3, 3, p)
    theta[::4] = 0.0                                   # zero true values (inertia products)
    theta_hat = 0.8 * theta + (0.2 * theta) * (1 - np.exp(-t))[:, None]
    return SimResult(t=t, q=qd - err, v=np.zeros_like(qd), q_desired=qd, qd_desired=qd,
                     tau_cmd=tau_cmd, tau_applied=np.clip(tau_cmd, -limit, limit),
                     theta_hat=theta_hat, filter_output=np.zeros_like(qd),
                     controller_state=np.zeros((t.size, 1)), theta_true=theta,
                     torque_limit=limit, joint_names=[f"j{i + 1}" for i in range(n)])


def _data_axes(fig):
    return [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]


def _legends(fig):
    return list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]


def assert_legends_outside(fig):
    """No legend's box overlaps the data area of any axes (after drawing)."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    legends = _legends(fig)
    for leg in legends:
        box = leg.get_window_extent(renderer)
        for ax in fig.axes:
            area = ax.get_window_extent(renderer)
            texts = [t.get_text() for t in leg.get_texts()]
            assert not box.overlaps(area), f"legend {texts} overlaps axes {ax.get_title()!r}"
    return legends


def _close(fig):
    import matplotlib.pyplot as plt
    plt.close(fig)


@pytest.mark.parametrize("n", [2, 3, 6, 7])
@pytest.mark.parametrize("make", [plots.plot_tracking, plots.plot_torques])
def test_one_panel_per_joint_shared_time_and_legend_outside(make, n):
    fig = make(synthetic(n=n, p=3))
    axes = _data_axes(fig)
    assert len(axes) == n
    columns = {round(ax.get_position().x0, 3) for ax in axes}
    assert len(columns) == (1 if n <= 3 else 2)
    assert all(ax.get_shared_x_axes().joined(axes[0], ax) for ax in axes)
    assert sum(ax.get_xlabel() == "time [s]" for ax in axes) == len(columns)
    assert all(f"j{i + 1}" in ax.get_ylabel() for i, ax in enumerate(axes))
    assert assert_legends_outside(fig)
    _close(fig)


def test_torque_units_per_joint_and_limits_marked():
    r = synthetic(n=6)
    fig = plots.plot_torques(r)
    for i, ax in enumerate(_data_axes(fig)):
        assert "[N·m]" in ax.get_ylabel()
        assert f"{r.torque_limit[i]:g}" in ax.get_title(loc="left")
        ys = {float(line.get_ydata()[0]) for line in ax.get_lines() if len(line.get_ydata()) == 2}
        assert {r.torque_limit[i], -r.torque_limit[i]} <= ys
    _close(fig)


def test_clipped_intervals_are_shaded_wide_enough_and_named():
    r = synthetic(n=2, clip=(1.0, 1.006))
    (a, b), = plots.clipped_intervals(r.t, np.abs(r.tau_cmd[:, -1]) > r.torque_limit[-1])
    assert (a, b) == pytest.approx((1.0, 1.006), abs=1e-9)
    fig = plots.plot_torques(r)
    first, last = _data_axes(fig)
    assert not first.patches                               # joint 1 never clips
    assert len(last.patches) == 1
    span = last.patches[0]
    x0, x1 = span.get_x(), span.get_x() + span.get_width()
    assert x0 <= 1.0 and x1 >= 1.006
    assert x1 - x0 >= plots.CLIP_SPAN_MIN_FRACTION * 4.0 - 1e-12
    assert "clipped" in fig.get_suptitle() and "0.006 s" in fig.get_suptitle()
    texts = [t.get_text() for leg in _legends(fig) for t in leg.get_texts()]
    assert any("clipped" in t for t in texts)
    _close(fig)
    fig = plots.plot_torques(synthetic(n=2))
    assert not any(ax.patches for ax in fig.axes) and "clipped" not in fig.get_suptitle()
    _close(fig)


def test_nearby_clipped_intervals_merge_into_one_span():
    r = synthetic(n=2)
    lim = r.torque_limit[-1]
    for start in (2.0, 2.004, 2.008, 2.012, 2.016):      # five 2 ms clips 2 ms apart
        r.tau_cmd[(r.t >= start - 1e-9) & (r.t < start + 0.002 - 1e-9), -1] = 2 * lim
    assert len(plots.clipped_intervals(r.t, np.abs(r.tau_cmd[:, -1]) > lim)) == 5
    fig = plots.plot_torques(r)
    assert len(_data_axes(fig)[-1].patches) == 1
    _close(fig)


def test_settling_time_and_threshold_marked():
    r = synthetic(n=3, settle_at=1.5)
    settled = compute_metrics(r)["settling_time_s"]
    fig = plots.plot_tracking_error(r)
    label = f"settled t = {settled:.2f} s"
    for ax in _data_axes(fig):
        marks = [ln for ln in ax.get_lines() if ln.get_label() == label]
        assert marks and float(marks[0].get_xdata()[0]) == pytest.approx(settled)
    log_ax = _data_axes(fig)[1]
    assert any(float(ln.get_ydata()[0]) == SETTLE_TOLERANCE_RAD for ln in log_ax.get_lines()
               if len(ln.get_ydata()) == 2)
    texts = [t.get_text() for leg in assert_legends_outside(fig) for t in leg.get_texts()]
    assert label in texts and "threshold 1e-3 rad" in texts
    _close(fig)

    fig = plots.plot_tracking_error(synthetic(n=3, settle_at=None))
    texts = [t.get_text() for leg in _legends(fig) for t in leg.get_texts()]
    assert "not settled" in texts and "not settled" in fig.get_suptitle()
    assert not any(ln.get_label().startswith("settled") for ax in fig.axes for ln in ax.get_lines())
    _close(fig)


@pytest.mark.parametrize("p", [5, 12])
def test_parameters_small_multiples_with_braced_subscripts(p):
    fig = plots.plot_parameters(synthetic(p=p))
    axes = _data_axes(fig)
    assert len(axes) == p
    titles = [ax.get_title() for ax in axes]
    assert all(rf"$\hat\theta_{{{k + 1}}}$" in titles[k] for k in range(p))
    if p >= 10:
        assert r"\hat\theta_{10}" in titles[9] and r"\hat\theta_10" not in titles[9]
    for ax in axes:                       # the estimate and its dashed true value, same colour
        solid, dashed = ax.get_lines()[:2]
        assert dashed.get_linestyle() == "--" and solid.get_color() == dashed.get_color()
    assert assert_legends_outside(fig)
    _close(fig)


@pytest.mark.parametrize("p", [36, 43])
def test_many_parameters_as_normalised_errors_without_legend_over_data(p):
    r = synthetic(n=6, p=p)
    fig = plots.plot_parameters(r)
    assert fig.axes[2].images, "heat map of normalised errors"
    rel, floor = plots.normalised_parameter_error(r)
    assert rel.shape == r.theta_hat.shape and np.isfinite(rel).all() and floor > 0
    assert rel[0] == pytest.approx(np.where(r.theta_true == 0, 0.0, -0.2 * np.sign(r.theta_true)
                                            * np.abs(r.theta_true) / np.maximum(
                                                np.abs(r.theta_true), floor)))
    traces = fig.axes[1].get_legend().get_texts()
    assert len(traces) == plots.REPRESENTATIVE_TRACES
    assert all(t.get_text().startswith(r"$\theta_{") for t in traces)
    assert_legends_outside(fig)
    _close(fig)


def test_non_adaptive_run_has_a_parameter_figure():
    r = synthetic(p=0)
    fig = plots.plot_parameters(r)
    assert "no parameter estimates" in fig.axes[0].texts[0].get_text()
    _close(fig)


@pytest.mark.parametrize("p", [5, 36])
def test_a_diverged_run_still_gets_its_four_figures(tmp_path, p):
    r = synthetic(n=3, p=p)
    for name in ("q", "tau_cmd", "tau_applied", "theta_hat"):
        getattr(r, name)[-50:] = np.nan
    r.status = "diverged"
    paths = plots.save_figures(r, tmp_path)
    assert [q.name for q in paths] == list(plots.FIGURE_NAMES)
    assert all(q.stat().st_size > 10_000 for q in paths)
    fig = plots.plot_tracking_error(r)
    assert "not settled" in fig.get_suptitle()
    _close(fig)


def test_rolling_max_is_a_centred_window_max_and_keeps_nan():
    x = np.array([0.0, 5.0, 1.0, 0.0, 0.0, np.nan, np.nan, np.nan])
    out = comparison_plots.rolling_max(x[:, None], 3)[:, 0]
    assert out[:5].tolist() == [5.0, 5.0, 5.0, 1.0, 0.0]
    assert out[5] == 0.0 and np.isnan(out[6]) and np.isnan(out[7])


@pytest.fixture(scope="module")
def experiment_rows(tmp_path_factory):
    """Rows of a fake experiment: a Monte Carlo group of 3 runs and a chattering single run."""
    root = tmp_path_factory.mktemp("exp")
    rows = []
    for k in range(3):
        r = synthetic(n=2, seed=k)
        save_result(r, root / f"mc{k}")
        rows.append({"label": "adaptive", "point": 0, "folder": root / f"mc{k}",
                     "saturated_time_s": 0.0, "final_error_rad": 1e-4})
    r = synthetic(n=2, seed=9)
    chatter = np.where(np.arange(r.t.size) % 4 == 0, 1.0, 0.2)[:, None] * r.torque_limit
    r.tau_applied = r.tau_cmd = chatter
    save_result(r, root / "pd")
    rows.append({"label": "pd", "point": 0, "folder": root / "pd", "saturated_time_s": 2.0,
                 "final_error_rad": 1e-2})
    return rows


def test_comparison_bands_say_they_are_min_max_over_n_runs(experiment_rows):
    groups = comparison_plots._groups(experiment_rows)
    for make in (comparison_plots.plot_error_envelopes, comparison_plots.plot_theta_convergence):
        fig = make(groups)
        texts = [t.get_text() for leg in assert_legends_outside(fig) for t in leg.get_texts()]
        assert any("min–max over 1–3 runs" in t for t in texts)
        assert "min–max" in fig.axes[0].get_title()
        _close(fig)


def test_torque_vs_limit_draws_chatter_faintly_under_the_others(experiment_rows):
    groups = comparison_plots._groups(experiment_rows)
    fig = comparison_plots.plot_torque_vs_limit(groups)
    axes = _data_axes(fig)
    assert len(axes) == 2
    for ax in axes:
        faint = [ln for ln in ax.get_lines() if ln.get_alpha() is not None and ln.get_alpha() < 0.5]
        assert len(faint) == 1, "only the chattering controller's raw signal is drawn faintly"
        limit = [ln for ln in ax.get_lines() if list(ln.get_ydata()) == [100, 100]]
        assert limit and limit[0].get_zorder() > max(ln.get_zorder() for ln in faint)
        solid = [ln for ln in ax.get_lines() if ln.get_alpha() is None and len(ln.get_ydata()) > 2]
        assert len(solid) == 2
        pd_env = max(solid, key=lambda ln: np.nanmean(ln.get_ydata()))
        assert pd_env.get_zorder() < min(ln.get_zorder() for ln in solid if ln is not pd_env)
    texts = [t.get_text() for leg in assert_legends_outside(fig) for t in leg.get_texts()]
    assert "pd (clipped 2.00 s)" in texts and any("limit" in t for t in texts)
    _close(fig)


def test_torque_vs_limit_zooms_in_and_says_so_when_far_below_the_limit(experiment_rows):
    groups = comparison_plots._groups(experiment_rows[:3])    # the smooth group: 30 % of τ_max
    fig = comparison_plots.plot_torque_vs_limit(groups)
    for ax in _data_axes(fig):
        assert ax.get_ylim()[1] < 50
        assert any("off scale" in t.get_text() for t in ax.texts)
    _close(fig)
