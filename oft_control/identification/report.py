"""The identification report: a text for people (`format_report`) and a JSON-ready dict
(`report_dict`) with the same figures."""

from __future__ import annotations

import numpy as np

from ..model.friction_terms import COEFFICIENTS
from .pipeline import Identification


def _vec(values, fmt: str = "{:.4g}") -> str:
    return "(" + ", ".join(fmt.format(float(v)) for v in values) + ")"


def format_report(found: Identification) -> str:
    """The report of one identification (what was done, the held-out errors, parameters)."""
    s, f, o = found.log_summary, found.filtered, found.options
    t, _, _ = found.held_out()
    kept = f.kept(f.t)
    ols, fit = found.least_squares, found.consistent
    lines = [
        f"log                 {s['source']}: {s['samples']} samples, {s['duration_s']:.3f} s, "
        f"{s['sample_rate_hz']:.4g} Hz" + (", q̇ logged" if s["velocities_logged"] else ""),
        f"filters             {f.describe()}",
        f"fit / held out      {kept[0]:.3f}–{kept[found.split - 1]:.3f} s / "
        f"{t[0]:.3f}–{t[-1]:.3f} s (last {100 * o.holdout:g} %)",
        f"model               {found.model.num_base} base parameters"
        + (" (with armature)" if found.model.armature else "")
        + f" + friction {'+'.join(found.model.blocks) or 'none'} (ε = {o.coulomb_smoothing:g} "
          f"rad/s): {found.model.num_parameters} parameters",
        f"condition number    {ols.condition_number:.4g} (regressor of the fit part)",
        f"residual σ          {ols.sigma:.4g} N·m (least squares, filtered τ)",
        f"consistent fit      λ = {fit.regularisation:g} (N·m)², data cost above least squares "
        f"{fit.data_cost:.3g} (N·m)², regularisation cost {fit.regularisation_cost:.3g}, min eig(J) "
        f"{fit.min_pseudo_inertia_eigenvalue:.3g} kg·m², {fit.iterations} evaluations "
        f"({fit.message})",
        "",
        "held-out RMS torque error per joint, N·m (vs measured τ, predicted as L Y_rb θ + Y_f θ "
        "| vs τ through L, predicted as L Y θ; L the parallel filter, Y_f the friction columns)",
    ]
    width = max(len(k) for k in found.rms)
    for name, rms in found.rms.items():
        lines.append(f"  {name:<{width}}  {_vec(rms, '{:.4f}')} | "
                     f"{_vec(found.rms_filtered[name], '{:.4f}')}")
    if found.truth_error is not None:
        lines += ["", "against the true θ (known for a simulated log): RMS(Y (θ̂ − θ)) / RMS(Y θ) "
                      "on the held-out part, per joint"]
        for name, rel in found.truth_error.items():
            lines.append(f"  {name:<{width}}  {_vec(rel, '{:.4f}')}")
    poor = found.poorly_excited
    lines += ["", f"poorly excited (σ/|θ| > {o.poor_excitation_pct:g} %): "
              + (", ".join(poor) if poor else "none")]
    friction = found.identified_friction()
    if friction is not None:
        for c in COEFFICIENTS.values():
            if getattr(friction, c.name) is not None and not c.shared:
                lines.append(f"{c.name:<19} {_vec(getattr(friction, c.name))} {c.unit}")
    arm = found.identified_armature()
    if arm is not None:
        folded = found.folded_armature()
        lines.append(f"armature            {_vec(arm)} kg·m²" + (
            f" ({', '.join(folded)}: folded into a link's base parameter, split from it by "
            f"the regularisation only)" if folded else ""))
    lines += ["", _parameter_table(found)]
    timing = ", ".join(f"{k} {v:.2f}" for k, v in found.timings.items())
    lines.append(f"\ntimings             {timing} s")
    return "\n".join(lines)


def _parameter_table(found: Identification) -> str:
    ols, fit = found.least_squares, found.consistent
    rel = ols.relative_std_pct()
    head = f"{'parameter':<28} {'URDF':>10} {'least sq.':>10} {'± σ':>9} {'σ %':>7} {'consistent':>10}"
    if found.true_theta is not None:
        head += f" {'truth':>10}"
    rows = [head]
    for k, name in enumerate(found.model.parameter_names):
        row = (f"{name:<28} {found.catalogue_theta[k]:>10.4g} {ols.theta[k]:>10.4g} "
               f"{ols.std[k]:>9.2g} {min(rel[k], 9999):>7.1f} {fit.theta[k]:>10.4g}")
        if found.true_theta is not None:
            row += f" {found.true_theta[k]:>10.4g}"
        rows.append(row)
    return "\n".join(rows)


def report_dict(found: Identification) -> dict:
    """The report's figures as plain values (JSON-ready)."""
    ols, fit = found.least_squares, found.consistent
    friction = found.identified_friction()
    arm = found.identified_armature()
    return {
        "log": found.log_summary, "filters": found.filtered.describe(),
        "options": {k: (list(v) if isinstance(v, tuple) else v)
                    for k, v in found.options.__dict__.items()},
        "joint_names": list(found.robot.joint_names),
        "condition_number": ols.condition_number, "residual_sigma_Nm": ols.sigma,
        "held_out_rms_Nm": {k: v.tolist() for k, v in found.rms.items()},
        "held_out_rms_filtered_Nm": {k: v.tolist() for k, v in found.rms_filtered.items()},
        "parameter_names": list(found.model.parameter_names),
        "theta_urdf": found.catalogue_theta.tolist(),
        "theta_least_squares": ols.theta.tolist(), "std_least_squares": ols.std.tolist(),
        "theta_consistent": fit.theta.tolist(),
        "theta_true": None if found.true_theta is None else np.asarray(found.true_theta).tolist(),
        "poorly_excited": found.poorly_excited,
        "truth_error_relative": None if found.truth_error is None else {
            k: v.tolist() for k, v in found.truth_error.items()},
        "friction": None if friction is None else friction.to_dict(),
        "armature": None if arm is None else arm.tolist(),
        "consistent_fit": {"regularisation": fit.regularisation, "data_cost": fit.data_cost,
                           "regularisation_cost": fit.regularisation_cost,
                           "min_pseudo_inertia_eigenvalue": fit.min_pseudo_inertia_eigenvalue,
                           "evaluations": fit.iterations, "message": fit.message},
        "timings_s": found.timings,
    }
