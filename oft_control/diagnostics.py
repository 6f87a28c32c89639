"""Integrity checks of a robot model: at load time (masses, inertias) and the `oft check` report.

The report compares independent computations, each with its figure and a pass/fail verdict:
Y_full·π vs RNEA, the base-parameter reduction (count, conditioning, Y_base·θ_base = RNEA),
Ṁ − 2C skew-symmetry, Ẏ_d vs a central time difference along the default trajectory, and the
gravity bound sup_q |g_i(q)| vs the effort limit per joint (a warning only: then only some
postures can be held).

Thresholds scale with the model: an identity passes when its error is ≤ 100·ε·p (× the
conditioning of the base map for Y_base) relative to the size max(|Y|·|π|) of the p summed
terms (`identity_tolerance`); a finite-difference row passes when its error is ≤ 10 × (the
truncation estimate |D(2h) − D(h)|/3 + the rounding estimate n·ε·|f|/h) of its difference
D of step h (`difference_tolerance`). Each row's threshold column shows the value and rule.
The load-time mass and inertia checks live in `inertia_checks`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .errors import ConfigError
from .model.inertia import inertial_problems
from .model.robot import Robot

log = logging.getLogger(__name__)

@dataclass(frozen=True)
class CheckRow:
    """One line of the report: the check, its figure, the threshold and the verdict.

    ``status`` is ``pass``, ``FAIL`` or ``warn`` (a warning does not fail the report).
    """

    name: str
    figure: str
    threshold: str
    status: str
    detail: str = ""


@dataclass
class CheckReport:
    """All rows of `check_robot`; ``passed`` is False when any row failed."""

    robot: str
    rows: list[CheckRow]

    @property
    def passed(self) -> bool:
        """True when no row has status ``FAIL`` (warnings do not fail)."""
        return all(r.status != "FAIL" for r in self.rows)

    def format(self) -> str:
        """A plain-text table (one row per check, then the details of failures and warnings)."""
        head = ("check", "figure", "threshold", "result")
        table = [head] + [(r.name, r.figure, r.threshold, r.status) for r in self.rows]
        widths = [max(len(row[i]) for row in table) for i in range(4)]
        lines = [f"oft check {self.robot}"]
        for k, row in enumerate(table):
            lines.append("  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip())
            if k == 0:
                lines.append("  ".join("-" * w for w in widths))
        notes = [f"{r.status}: {r.name}: {r.detail}" for r in self.rows
                 if r.detail and r.status != "pass"]
        lines += notes
        lines.append("result: " + ("PASS" if self.passed else "FAIL"))
        return "\n".join(lines)


# --- the `oft check` report -------------------------------------------------------------------

def _bounds(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = robot.position_limits
    lo = np.where(np.isfinite(lo) & (lo > -10), lo, -np.pi)
    hi = np.where(np.isfinite(hi) & (hi < 10), hi, np.pi)
    return lo, hi


GRAVITY_SAMPLES = 2000
"""Random postures of `gravity_bound` before the local maximisation."""
MAX_CHECK_SAMPLES = 10_000
"""Largest ``samples`` of `check_robot` (``oft check --samples``): more adds time, not insight."""
FD_SAFETY = 10.0
"""Safety factor of the finite-difference thresholds over their error estimate."""
SKEW_STEP = 1e-6
"""Step h of the q-difference of M along v in the skew check (q ± h·v)."""
TIME_STEP = 1e-4
"""Step h, s, of the time difference of Y_d in the Ẏ_d check."""
ROUNDING_SAFETY = 100.0
"""Safety factor of the rounding thresholds of the identity checks (ε·terms·this)."""
EPS = float(np.finfo(float).eps)


def _ascend(value, gradient, q: np.ndarray, lo: np.ndarray, hi: np.ndarray,
            iterations: int = 200) -> float:
    """Local maximum of a smooth f on the box [lo, hi] from q by spectral projected gradient
    ascent: steps of Barzilai–Borwein length along the gradient, projected on the box and
    halved until f increases; stops when a step moves q by < 1e-10 rad or raises f by
    < 1e-12 relative. Returns the best f. (`gradient` is called on accepted points only.)"""
    f, grad = value(q), gradient(q)
    alpha = 0.1 / max(float(np.abs(grad).max()), 1e-300)
    for _ in range(iterations):
        for _ in range(40):                     # backtracking
            trial = np.clip(q + alpha * grad, lo, hi)
            trial_f = value(trial)
            if trial_f > f:
                break
            alpha *= 0.5
        else:
            break
        trial_grad = gradient(trial)
        step, change = trial - q, trial_grad - grad
        gain, q, f, grad = trial_f - f, trial, trial_f, trial_grad
        if float(np.abs(step).max()) < 1e-10 or gain <= 1e-12 * abs(f):
            break
        curvature = -float(step @ change)        # > 0 where f is locally concave
        alpha = float(step @ step) / curvature if curvature > 0 else 2 * alpha
        alpha = min(max(alpha, 1e-12), 1e3)
    return f


def gravity_bound(robot: Robot, samples: int = GRAVITY_SAMPLES, seed: int = 0,
                  starts: int | None = None) -> np.ndarray:
    """sup_q |g_i(q)| within the position limits, N·m (n,): random samples, then a local
    maximisation of each |g_i| (`_ascend` with Pinocchio's analytic ∂g/∂q) from the home
    posture and from its best `starts` samples (default 3; 1 beyond 12 joints, 0 beyond 50:
    each start costs about n² per step). A lower bound of the true supremum, tight in practice (g is a
    smooth trigonometric polynomial)."""
    lo, hi = _bounds(robot)
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(seed)
    qs = rng.uniform(lo, hi, size=(samples, robot.nv))
    g = np.abs(np.array([pin.computeGeneralizedGravity(model, data, q) for q in qs]))
    best = g.max(axis=0)
    home = np.clip(robot.home_posture(), lo, hi)
    if starts is None:
        starts = 3 if robot.nv <= 12 else 1 if robot.nv <= 50 else 0
    for i in range(robot.nv):
        def value(q: np.ndarray, i: int = i) -> float:
            return abs(float(pin.computeGeneralizedGravity(model, data, q)[i]))

        def gradient(q: np.ndarray, i: int = i) -> np.ndarray:
            gi = float(pin.computeGeneralizedGravity(model, data, q)[i])
            dg = pin.computeGeneralizedGravityDerivatives(model, data, q)[i]
            return dg if gi >= 0 else -dg
        best_samples = qs[np.argsort(g[:, i])[qs.shape[0] - starts:]] if starts > 0 else qs[:0]
        for start in [home, *best_samples]:
            best[i] = max(best[i], _ascend(value, gradient, start.copy(), lo, hi))
    return best


def difference_tolerance(truncation: float, rounding: float, scale: float) -> float:
    """Threshold of a finite-difference check, relative to `scale`: `FD_SAFETY` × (the
    truncation estimate + the rounding estimate) / scale.

    For a central difference D(h) = [f(x + h) − f(x − h)] / 2h the truncation error is
    h² f‴/6 ≈ |D(2h) − D(h)| / 3 (Richardson: it grows as h²) and the rounding error is about
    n·ε·|f| / h (f computed with relative error n·ε over an n-joint chain); both scale with
    the model (size, magnitudes, the trajectory's frequencies), unlike a fixed 1e-6.
    """
    return FD_SAFETY * (truncation + rounding) / max(scale, 1e-300)


def _relative(err: float, scale: float) -> float:
    return float(err / max(scale, 1e-300))


def _check(name: str, threshold: str, compute) -> CheckRow:
    """Run one numeric check; an exception becomes a FAIL row naming it."""
    try:
        return compute()
    except Exception as exc:  # a check must report, not crash the report
        log.debug("check %s raised", name, exc_info=True)
        return CheckRow(name, "error", threshold, "FAIL",
                        f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}")


def _verdict(name: str, err: float, tol: float, rule: str) -> CheckRow:
    return CheckRow(name, f"{err:.1e} rel", f"≤ {tol:.1e} ({rule})",
                    "pass" if err <= tol else "FAIL")


def skew_row(robot: Robot, states) -> CheckRow:
    """Ṁ − 2C skew-symmetry: Ṁ by a central q-difference along v, step `SKEW_STEP`.

    Figure: max |N + Nᵀ| / (2 max |Ṁ|) with N = Ṁ − 2C, i.e. |Ṁ − C − Cᵀ| / |Ṁ|. Threshold: `difference_tolerance` with
    truncation |D(2h) − D(h)|/3 and rounding n·ε·|M|/h (h = `SKEW_STEP`).
    """
    h, n = SKEW_STEP, robot.nv
    worst = trunc = rounding = scale = 0.0
    for q, v, _ in states:
        m_p, m_m = robot.mass_matrix(q + h * v), robot.mass_matrix(q - h * v)
        m_dot = (m_p - m_m) / (2 * h)
        m_dot2 = (robot.mass_matrix(q + 2 * h * v) - robot.mass_matrix(q - 2 * h * v)) / (4 * h)
        c = robot.coriolis_matrix(q, v)
        worst = max(worst, float(np.abs(m_dot - c - c.T).max()))   # |N + Nᵀ| / 2
        trunc = max(trunc, float(np.abs(m_dot2 - m_dot).max()) / 3)
        rounding = max(rounding, n * EPS * float(np.abs(m_p).max()) / h)
        scale = max(scale, float(np.abs(m_dot).max()))
    # N + Nᵀ = 2 (Ṁ − C − Cᵀ) for N = Ṁ − 2C: the error of D(h) as an estimate of C + Cᵀ.
    return _verdict("Ṁ − 2C skew", _relative(worst, scale),
                    difference_tolerance(trunc, rounding, scale), "10·(trunc.+round.)")


def ydot_row(regressor, trajectory, label: str, times=None) -> CheckRow:
    """Ẏ_d (`regressor.time_derivative`) vs a central time difference of Y_d, step `TIME_STEP`.

    Figure: max |Ẏ − D(h)| / max |D(h)| over the times. Threshold: `difference_tolerance`
    with truncation |D(2h) − D(h)|/3 (plus |Ẏ(2s) − Ẏ(s)|/3 for a regressor whose Ẏ is
    itself a q-difference of step s) and rounding n·ε·|Y|·(1/h + max(1, |q̇|)/s).
    """
    from .regressor.base_parameters import BaseParameterRegressor

    def y_at(time: float) -> np.ndarray:
        state = trajectory.evaluate(time)
        return regressor.matrix(state.q, state.qd, state.qdd)

    h = TIME_STEP
    differenced = isinstance(regressor, BaseParameterRegressor)
    q_step = 1e-5                                  # BaseParameterRegressor.time_derivative's
    n = regressor.num_joints
    worst = trunc = rounding = scale = 0.0
    for t in (np.linspace(0.5, 6.0, 12) if times is None else times):
        s = trajectory.evaluate(t)
        ys = {k: y_at(t + k * h) for k in (-2, -1, 1, 2)}
        d1 = (ys[1] - ys[-1]) / (2 * h)
        d2 = (ys[2] - ys[-2]) / (4 * h)
        if differenced:
            analytic = regressor.time_derivative(s.q, s.qd, s.qdd, s.qddd, step=q_step)
            analytic2 = regressor.time_derivative(s.q, s.qd, s.qdd, s.qddd, step=2 * q_step)
            own = float(np.abs(analytic2 - analytic).max()) / 3
            inv_steps = 1 / h + max(1.0, float(np.max(np.abs(s.qd)))) / q_step
        else:
            analytic = regressor.time_derivative(s.q, s.qd, s.qdd, s.qddd)
            own, inv_steps = 0.0, 1 / h
        worst = max(worst, float(np.abs(analytic - d1).max()))
        trunc = max(trunc, float(np.abs(d2 - d1).max()) / 3 + own)
        rounding = max(rounding, n * EPS * float(np.abs(ys[1]).max()) * inv_steps)
        scale = max(scale, float(np.abs(d1).max()))
    return _verdict(label, _relative(worst, scale), difference_tolerance(trunc, rounding, scale),
                    "10·(trunc.+round.)")


def base_samples(robot: Robot) -> int | None:
    """States stacked for the base-parameter QR: the regressor's default (≥ 20 rows per full
    parameter) up to 12 joints, else 2 rows per full parameter (random states are generic, so
    the rank shows with any oversampling, and the QR costs rows × columns²: minutes for a
    100-joint chain with the default)."""
    if robot.nv <= 12:
        return None
    return -(-2 * 10 * robot.num_bodies // robot.nv) + 1


def identity_tolerance(num_terms: int, condition: float = 1.0) -> float:
    """Threshold of an exact identity computed two ways (Y·π vs RNEA), relative to the size
    max (|Y|·|π|) of the summed terms: `ROUNDING_SAFETY` · ε · terms · condition (a sum of p
    products has rounding error ≤ p·ε·|Y|·|π|; the base map K adds its conditioning)."""
    return ROUNDING_SAFETY * EPS * num_terms * max(condition, 1.0)


def rank_truncation_bound(regressor, dependent_parameters: float, scale: float) -> float:
    """Relative error of Y_base·θ_base that the rank decision itself allows: the columns
    treated as dependent are only numerically so (|R_ii| ≤ rank_tol·|R_00|, e.g. joint frames
    whose angles the URDF rounds), each within |R_rr| (`dropped_pivot`, the first dropped
    pivot of the stacked QR) of the base columns' span, so Y_base θ_base − Y π is at most
    |R_rr| · Σ|π_dependent| per stacked row; relative to `scale` (max |Y|·|θ|, N·m)."""
    return float(regressor.dropped_pivot * dependent_parameters / max(scale, 1e-300))


def base_identity_row(err: float, tol: float, truncation: float,
                      dropped: float = 0.0) -> CheckRow:
    """The Y_base·θ_base vs RNEA row: pass within rounding (`identity_tolerance`), a warning
    when the excess is within the rank truncation bound (`rank_truncation_bound`: the model's
    dependent columns are nearly, not exactly, dependent), FAIL beyond both."""
    name, rule = "Y_base·θ_base vs RNEA", "100·ε·p·cond"
    if err <= tol or truncation <= 0:
        return _verdict(name, err, tol, rule)
    threshold = f"≤ {tol:.1e} ({rule}), warn ≤ {tol + truncation:.1e} (|R_rr|·Σ|π_dep|)"
    if err > tol + truncation:
        return CheckRow(name, f"{err:.1e} rel", threshold, "FAIL")
    return CheckRow(name, f"{err:.1e} rel", threshold, "warn",
                    f"above rounding but within the rank truncation: columns with |R_ii| up to "
                    f"{dropped:.1e}·|R_00| were taken as dependent, so they are nearly, not "
                    f"exactly dependent (e.g. joint angles rounded in the URDF, 1.57 for π/2); "
                    f"the base model reproduces RNEA to {err:.1e} relative")


def check_robot(robot: Robot, samples: int = 20, seed: int = 0,
                urdf_links: dict | None = None) -> CheckReport:
    """All integrity checks of `robot` with figures; see the module docstring.

    Args:
        robot: the model (loaded with ``check=False`` so that bad inertias are reported here).
        samples: random states for the identity checks, 1 … `MAX_CHECK_SAMPLES`.
        seed: seed of the random states.
        urdf_links: yourdfpy links by name (default: read from ``robot.urdf_path``).
    """
    from .regressor.base_parameters import BaseParameterRegressor, full_regressor, random_states
    from .regressor.two_link import TwoLinkRegressor
    from .trajectory import home_trajectory, paper_trajectory

    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or not (
            1 <= samples <= MAX_CHECK_SAMPLES):
        raise ConfigError(f"samples = {samples!r}: the number of random states per identity "
                          f"check must be an integer from 1 to {MAX_CHECK_SAMPLES}")
    if urdf_links is None and robot.urdf_path is not None:
        from .model.urdf import read_urdf
        urdf_links = read_urdf(robot.urdf_path, robot.package_dirs, warn=False).links
    rows: list[CheckRow] = []
    problems = inertial_problems(robot, urdf_links)
    masses = [robot.model.inertias[j].mass for j in range(1, robot.model.njoints)]
    mass_problems = [p for p in problems if ": mass" in p]
    inertia_problems = [p for p in problems if ": mass" not in p]
    rows.append(CheckRow("link masses", f"min {min(masses):.4g} kg over {len(masses)} bodies",
                         "> 0", "FAIL" if mass_problems else "pass", "; ".join(mass_problems)))
    rows.append(CheckRow("link inertias", f"{len(inertia_problems)} non-physical",
                         "PD, triangle ineq.", "FAIL" if inertia_problems else "pass",
                         "; ".join(inertia_problems)))
    armature = np.asarray(robot.model.armature, float)
    rows.append(CheckRow("armature", f"max {armature.max(initial=0):.4g} kg·m²", "reported",
                         "pass", "non-zero: modelled by n extra regressor columns"
                         if np.any(armature != 0) else ""))
    rng = np.random.default_rng(seed)
    states = list(random_states(robot, samples, rng))
    full_terms = 10 * robot.num_bodies

    def identity(matrix, theta, terms: int, condition: float = 1.0, scales: list | None = None):
        err = scale = 0.0
        for q, v, a in states:
            y = matrix(q, v, a)
            tau = robot.inverse_dynamics(q, v, a)
            err = max(err, float(np.abs(y @ theta - tau).max()))
            scale = max(scale, float((np.abs(y) @ np.abs(theta)).max()), float(np.abs(tau).max()))
        if scales is not None:
            scales.append(scale)
        return _relative(err, scale), identity_tolerance(terms, condition)

    def full_vs_rnea() -> CheckRow:
        pi = np.concatenate([robot.standard_parameters(), armature])
        err, tol = identity(lambda q, v, a: np.hstack([full_regressor(robot, q, v, a),
                                                       np.diag(a)]), pi, full_terms + robot.nv)
        return _verdict("Y_full·π vs RNEA", err, tol, "100·ε·p")
    rows.append(_check("Y_full·π vs RNEA", "100·ε·p", full_vs_rnea))

    base: list = []

    def base_parameters() -> CheckRow:
        reg = BaseParameterRegressor(robot, seed=seed, samples=base_samples(robot))
        base.append(reg)
        gap = reg.rank_gap[0] / max(reg.rank_gap[1], 1e-300)
        figure = (f"p = {reg.num_parameters} of {reg.num_full_parameters}, cond "
                  f"{reg.condition_number:.3g}, |R_ii| gap {reg.rank_gap[0]:.1e} → "
                  f"{reg.rank_gap[1]:.1e}")
        ok = gap >= 1e6 and np.isfinite(reg.condition_number)
        return CheckRow("base parameters", figure, "gap ≥ 1e6", "pass" if ok else "FAIL",
                        "" if ok else "no clear numerical rank: the base set is ill-defined")
    rows.append(_check("base parameters", "gap ≥ 1e6", base_parameters))

    def base_vs_rnea() -> CheckRow:
        reg = base[0]
        theta = reg.true_parameters(robot)
        scales: list[float] = []
        err, tol = identity(reg.matrix, theta, reg.num_full_parameters, reg.condition_number,
                            scales)
        dependent = np.abs(reg.full_parameters(robot)[reg.dependent]).sum()
        return base_identity_row(err, tol, rank_truncation_bound(reg, dependent, scales[0]),
                                 reg.rank_gap[1])
    rows.append(_check("Y_base·θ_base vs RNEA", "100·ε·p·cond", base_vs_rnea))
    rows.append(_check("Ṁ − 2C skew", "10·(trunc.+round.)", lambda: skew_row(robot, states)))

    lower, upper = robot.position_limits
    two_link = robot.name == "two_link" and robot.source == "bundled" and not robot.locked_joints
    rows.append(_check("Ẏ_d vs time difference", "10·(trunc.+round.)",
                       lambda: ydot_row(base[0], home_trajectory(robot.home_posture(), lower,
                                                                 upper),
                                        "Ẏ_d vs time difference")))
    if two_link:
        rows.append(_check("Ẏ_d closed form (T3)", "10·(trunc.+round.)",
                           lambda: ydot_row(TwoLinkRegressor(), paper_trajectory("T3"),
                                            "Ẏ_d closed form (T3)")))

    def gravity_rows() -> list[CheckRow]:
        bound = gravity_bound(robot, seed=seed)
        out = []
        for name, g, limit in zip(robot.joint_names, bound, robot.effort_limit):
            over = g > limit
            out.append(CheckRow(f"sup|g| {name}", f"{g:.4g} vs limit {limit:.4g} N·m",
                                "≤ limit (warn)", "warn" if over else "pass",
                                "only some postures can be held" if over else ""))
        return out
    try:
        rows.extend(gravity_rows())
    except Exception as exc:
        log.debug("gravity bound raised", exc_info=True)
        rows.append(CheckRow("gravity bound", "error", "≤ limit (warn)", "FAIL",
                             f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"))
    return CheckReport(robot.name, rows)
