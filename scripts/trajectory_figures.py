"""The figures of docs/trajectories.md: how the fit of a user's trajectory smooths a recording,
and the example UR5 pick-and-place (examples/trajectories/ur5_pick.csv) fitted and tracked.

    python scripts/trajectory_figures.py            # both figures, ≈ 1 min (a 12 s UR5 run)
    python scripts/trajectory_figures.py --only smoothing

docs/trajectory_smoothing.png: a 4 s two-joint motion at rest at both ends, "recorded" at
1 kHz with Gaussian noise σ; left, the fitted jerk q⃛_d for knot spacings Δ = 0.05, 0.1 (the
CSV default) and 0.2 s against the true jerk (σ = 5e-4 rad); right, for σ = 1e-4, 5e-4, 1e-3
rad, the worst jerk error and the worst position error of the fit against the true motion as
Δ varies (interpolating the samples, Δ = 0, gives a jerk error of 1e6–1e7 rad/s³: printed).

docs/ur5_pick.png: the CSV's samples and the fitted q_d per joint, the fitted jerk, and the
tracking error of `oft run --robot ur5 --trajectory examples/trajectories/ur5_pick.csv
--duration 12`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
T_END = 4.0
SPACINGS = (0.03, 0.05, 0.07, 0.1, 0.15, 0.2, 0.3, 0.4)
NOISES = (1e-4, 5e-4, 1e-3)


def motion(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """q (rad) and q⃛ (rad/s³) of b + A (1 − cos 2πt/T)²/4, at rest to the jerk at both ends."""
    x, k = 2 * np.pi * t / T_END, 2 * np.pi / T_END
    w = (1 - np.cos(x)) ** 2 / 4
    w3 = k ** 3 * (-np.sin(x) / 2 + np.sin(2 * x))
    amp = np.array([0.25, -0.35])
    return np.pi / 4 + np.outer(w, amp), np.outer(w3, amp)


def smoothing_figure(out: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from oft_control.trajectory_file import fit_spline

    rng = np.random.default_rng(2026)
    t = np.arange(0.0, T_END + 5e-4, 1e-3)
    tt = np.linspace(0.0, T_END, 4001)
    q_true, jerk_true = motion(tt)
    recordings = {s: motion(t)[0] + rng.normal(0.0, s, (t.size, 2)) for s in NOISES}
    fig, (left, right) = plt.subplots(1, 2, figsize=(13.5, 4.4))
    left.plot(tt, jerk_true[:, 0], "k", lw=2.5, label="true jerk (joint 1)")
    for spacing, colour in zip((0.05, 0.1, 0.2), ("tab:red", "tab:blue", "tab:green")):
        fit = fit_spline(t, recordings[5e-4], ("j1", "j2"), spacing)
        left.plot(tt, fit.evaluate(tt).qddd[:, 0], color=colour, lw=1,
                  label=f"fit, knots {spacing:g} s apart" + (" (default)" if spacing == 0.1
                                                             else ""))
    interp = fit_spline(t, recordings[5e-4], ("j1", "j2"), 0.0).evaluate(tt).qddd
    left.set(xlabel="t (s)", ylabel="jerk d³q_d/dt³ (rad/s³)",
             title=f"recording with σ = 5e-4 rad at 1 kHz\n(interpolated: peak jerk "
                   f"{np.abs(interp).max():.1e} rad/s³, off the scale)")
    left.legend(fontsize=8, loc="lower left")
    left.grid(alpha=0.3)
    for sigma, marker in zip(NOISES, ("o", "s", "^")):
        jerk_err, pos_err = [], []
        for spacing in SPACINGS:
            s = fit_spline(t, recordings[sigma], ("j1", "j2"), spacing).evaluate(tt)
            jerk_err.append(np.abs(s.qddd - jerk_true).max())
            pos_err.append(np.abs(s.q - q_true).max())
        line, = right.loglog(SPACINGS, jerk_err, marker=marker, label=f"jerk, σ = {sigma:g} rad")
        right.loglog(SPACINGS, np.array(pos_err) * 1e3, marker=marker, ls=":",
                     color=line.get_color(), label=f"position × 1000, σ = {sigma:g} rad")
        print(f"σ = {sigma:g} rad: worst jerk error "
              + ", ".join(f"{e:.3g}" for e in jerk_err) + " rad/s³ and position error "
              + ", ".join(f"{e:.2g}" for e in pos_err) + f" rad for Δ = {SPACINGS} s")
    pick = np.loadtxt(ROOT / "examples/trajectories/ur5_pick.csv", delimiter=",", skiprows=1)
    bias = [fit_spline(pick[:, 0], pick[:, 1:], tuple(f"j{i}" for i in range(6)),
                       spacing).fit["max_deviation_rad"] for spacing in SPACINGS]
    right.loglog(SPACINGS, np.array(bias) * 1e3, "k-.", marker="x",
                 label="deviation × 1000 from ur5_pick.csv (planner, no noise)")
    print("ur5_pick.csv: deviation " + ", ".join(f"{e:.2g}" for e in bias)
          + f" rad for Δ = {SPACINGS} s")
    right.axvline(0.1, color="grey", lw=0.8)
    right.axhline(np.abs(jerk_true).max(), color="k", lw=0.8, ls="--")
    right.text(0.031, np.abs(jerk_true).max() * 1.1, "peak true jerk", fontsize=8)
    right.set(xlabel="knot spacing Δ (s)", ylabel="worst error",
              title="jerk error (rad/s³), position error and deviation (mrad)")
    right.set_xticks(SPACINGS, [f"{x:g}" for x in SPACINGS])
    right.minorticks_off()
    right.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    right.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


def ur5_figure(out: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from oft_control.experiments.run_spec import RunSpec, run

    csv = ROOT / "examples/trajectories/ur5_pick.csv"
    samples = np.loadtxt(csv, delimiter=",", skiprows=1)
    result = run(RunSpec(robot="ur5", trajectory=str(csv), duration=12.0))
    from oft_control.trajectory_file import SplineTrajectory
    traj = SplineTrajectory.from_dict(result.config["trajectory"])
    tt = np.linspace(0.0, 12.0, 6001)
    s = traj.evaluate(tt)
    fig, axes = plt.subplots(3, 1, figsize=(9, 8.6), sharex=True)
    for j, name in enumerate(traj.joint_names):
        line, = axes[0].plot(tt, s.q[:, j], lw=1.2, label=name)
        axes[0].plot(samples[::5, 0], samples[::5, j + 1], ".", ms=3, color=line.get_color())
        axes[1].plot(tt, s.qddd[:, j], lw=1, color=line.get_color())
    axes[0].set(ylabel="q_d (rad)", title=f"ur5_pick.csv: samples (dots, every 5th) and the "
                                          f"fit (max deviation "
                                          f"{traj.fit['max_deviation_rad']:.1e} rad)")
    axes[0].legend(fontsize=7, ncol=6, loc="upper center", bbox_to_anchor=(0.5, -0.04),
                   frameon=False)
    axes[1].set(ylabel="d³q_d/dt³ (rad/s³)", title="fitted jerk (continuous; the planner's "
                                              "quintic segments have steps)")
    error = np.abs(result.q - result.q_desired).max(axis=1)
    axes[2].semilogy(result.t, np.maximum(error, 1e-8), "k", lw=1)
    axes[2].axhline(1e-3, color="grey", ls="--", lw=0.8)
    m = result.metrics()
    axes[2].set(xlabel="t (s)", ylabel="max_i |q̃_i| (rad)",
                title=f"oft run --robot ur5 --trajectory …/ur5_pick.csv --duration 12: final "
                      f"{m['final_error_rad']:.1e} rad, clipped {m['saturated_time_s']:g} s")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    print(f"wrote {out}: final error {m['final_error_rad']:.3g} rad, peak torque "
          f"{np.round(m['peak_torque_cmd_Nm'], 2).tolist()} N·m, clipped "
          f"{m['saturated_time_s']:g} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=["smoothing", "ur5"], default=None)
    parser.add_argument("--out-dir", type=Path, default=ROOT / "docs")
    args = parser.parse_args()
    if args.only in (None, "smoothing"):
        smoothing_figure(args.out_dir / "trajectory_smoothing.png")
    if args.only in (None, "ur5"):
        ur5_figure(args.out_dir / "ur5_pick.png")


if __name__ == "__main__":
    main()
