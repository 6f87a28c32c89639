"""Estimates of θ from a stacked regressor: ordinary least squares with standard deviations
from the residual, and a physically consistent fit (log-Cholesky link inertias, rotor
inertias and friction ≥ 0) regularised toward the catalogue URDF.

Least squares: θ̂ = argmin ‖W θ − τ‖², σ̂² = ‖W θ̂ − τ‖² / (N·n − p) (one noise level for
every row), cov θ̂ = σ̂² (WᵀW)⁻¹, from the SVD of W; cond(W) = s_max / s_min. A parameter is
poorly excited when its relative standard deviation 100·σ_θ/|θ̂| exceeds a threshold
(10 % by default, the usual criterion of Gautier & Khalil).

Consistent fit: the unknowns are the log-Cholesky coordinates of every body
(`identification.inertia`), the rotor inertias J_m ≥ 0, f_v ≥ 0, f_c ≥ 0 and free offsets;
the cost is

    ‖W θ(x) − τ‖² / (N·n)  +  λ / n_π · Σ_k ((π_k(x) − π_k,URDF) / s_k)²,

θ(x) = (K π(x), friction), K the base map, s_k a per-body scale (the body's catalogue mass
for m; mass × max(‖c‖, 5 cm) for m c; the largest principal moment for the inertia
entries; max(J_m, `ARMATURE_SCALE`) for J_m). λ (N·m)² is the stated weight: it pins the parameter
combinations the data cannot see (null space of W K) to the URDF and costs the data term
about λ·(relative change)² / n_π otherwise. Solved by `scipy.optimize.least_squares` (trust-
region reflective, bounds) on the p × p triangular factor of W, so its cost does not grow
with the log's length.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..errors import OftError
from . import inertia as lc
from .model import IdentificationModel, Stacked

log = logging.getLogger(__name__)

DEFAULT_REGULARISATION = 1e-4
"""λ of the consistent fit, (N·m)² (module docstring)."""
ARMATURE_SCALE = 1.0
"""Floor of the regularisation scale of a rotor inertia, kg·m²: a URDF's J_m (often 0) is a
weak guess, so the data, not the prior, sets every J_m that it can see."""
POOR_EXCITATION_PCT = 10.0
"""Relative standard deviation (%) above which a parameter is reported as poorly excited."""


@dataclass(frozen=True)
class LeastSquares:
    """Unconstrained fit: θ̂, its standard deviations, σ̂ (N·m), cond(W), rank."""

    theta: np.ndarray
    std: np.ndarray
    sigma: float
    condition_number: float
    singular_values: np.ndarray

    def relative_std_pct(self) -> np.ndarray:
        """100 · σ_θ / |θ̂| per parameter (inf where θ̂ = 0)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(self.theta != 0, 100 * self.std / np.abs(self.theta), np.inf)

    def poorly_excited(self, threshold_pct: float = POOR_EXCITATION_PCT) -> np.ndarray:
        """Indices of the parameters whose relative standard deviation exceeds the threshold."""
        return np.flatnonzero(self.relative_std_pct() > threshold_pct)


def least_squares_fit(stacked: Stacked) -> LeastSquares:
    """OLS of `stacked` with σ_θ from the residual (module docstring)."""
    w, tau = stacked.w, stacked.tau
    rows, p = w.shape
    if rows <= p:
        raise OftError(f"the fit part of the log has {rows} torque rows for {p} parameters; "
                       f"log longer or hold out less")
    u, s, vt = np.linalg.svd(w, full_matrices=False)
    if not s[-1] > 0:
        raise OftError("the regressor of the log is rank-deficient (a joint does not move?)")
    theta = vt.T @ ((u.T @ tau) / s)
    residual = w @ theta - tau
    sigma2 = float(residual @ residual) / (rows - p)
    std = np.sqrt(sigma2 * np.sum((vt.T / s) ** 2, axis=1))
    return LeastSquares(theta, std, float(np.sqrt(sigma2)), float(s[0] / s[-1]), s)


@dataclass(frozen=True)
class ConsistentFit:
    """Consistent fit: θ, the full parameters π (10 per body, then J_m), friction, the cost
    split (data, regularisation), the smallest pseudo-inertia eigenvalue, solver status."""

    theta: np.ndarray
    full_parameters: np.ndarray
    regularisation: float
    data_cost: float
    regularisation_cost: float
    min_pseudo_inertia_eigenvalue: float
    iterations: int
    message: str


def consistent_fit(model: IdentificationModel, stacked: Stacked, prior_full: np.ndarray,
                   start_theta: np.ndarray | None = None,
                   regularisation: float = DEFAULT_REGULARISATION) -> ConsistentFit:
    """The physically consistent fit of `stacked` (module docstring).

    Args:
        model: the identification model (base map, blocks).
        stacked: W and τ of the fit part of the log.
        prior_full: π_full of the catalogue URDF (10 per body, then J_m when identified).
        start_theta: a θ whose friction part starts the solver (e.g. the OLS fit; clipped ≥ 0).
        regularisation: λ, (N·m)², ≥ 0.
    """
    import scipy.linalg
    from scipy.optimize import least_squares

    nb, n = model.robot.num_bodies, model.num_joints
    n_pi = 10 * nb
    n_arm = n if model.armature else 0
    n_fric = model.num_parameters - model.num_base
    k_map = model.base.base_map()                               # (p_b, n_pi + n_arm)
    _, r = scipy.linalg.qr(stacked.w, mode="economic")
    q_tau = scipy.linalg.solve_triangular(r.T, stacked.w.T @ stacked.tau, lower=True)
    rows = stacked.w.shape[0]
    data_scale = 1.0 / np.sqrt(rows)
    scales = _scales(prior_full, nb, n_arm)
    reg_scale = np.sqrt(regularisation / (n_pi + n_arm)) / scales

    x0 = np.concatenate([lc.to_log_cholesky(prior_full[10 * b:10 * b + 10]) for b in range(nb)]
                        + [prior_full[n_pi:]] + [_friction_start(model, start_theta, n_fric)])
    lower = np.full(x0.size, -np.inf)
    lower[n_pi:n_pi + n_arm] = 0.0
    for b in model.blocks:
        if b != "offset":
            s = model.block(b)
            lower[n_pi + n_arm + s.start - model.num_base:n_pi + n_arm + s.stop
                  - model.num_base] = 0.0
    x0 = np.maximum(x0, lower)

    def unpack(x):
        pi = lc.from_log_cholesky_many(x[:n_pi].reshape(nb, 10)).ravel()
        return np.concatenate([pi, x[n_pi:n_pi + n_arm]]), x[n_pi + n_arm:]

    def residual(x):
        full, fric = unpack(x)
        theta = np.concatenate([k_map @ full, fric])
        return np.concatenate([data_scale * (r @ theta - q_tau),
                               reg_scale * (full - prior_full)])

    def jacobian(x):
        d_full = np.zeros((n_pi + n_arm, x.size))
        blocks = lc.log_cholesky_jacobian(x[:n_pi].reshape(nb, 10))
        for b in range(nb):
            d_full[10 * b:10 * b + 10, 10 * b:10 * b + 10] = blocks[b]
        d_full[n_pi:, n_pi:n_pi + n_arm] = np.eye(n_arm)
        d_theta = np.vstack([k_map @ d_full,
                             np.hstack([np.zeros((n_fric, n_pi + n_arm)), np.eye(n_fric)])])
        return np.vstack([data_scale * (r @ d_theta), reg_scale[:, None] * d_full])

    sol = least_squares(residual, x0, jac=jacobian, bounds=(lower, np.full(x0.size, np.inf)),
                        method="trf", x_scale=1.0, xtol=1e-10, ftol=1e-10, gtol=1e-10,
                        max_nfev=1000)
    full, fric = unpack(sol.x)
    res = residual(sol.x)
    data_part = res[:r.shape[0]]
    margin = min(lc.consistency_margin(full[10 * b:10 * b + 10]) for b in range(nb))
    log.info("consistent fit: %s after %d evaluations", sol.message, sol.nfev)
    return ConsistentFit(np.concatenate([k_map @ full, fric]), full, float(regularisation),
                         float(data_part @ data_part), float(res[r.shape[0]:] @ res[r.shape[0]:]),
                         margin, int(sol.nfev), str(sol.message))


def _friction_start(model: IdentificationModel, theta, n_fric: int) -> np.ndarray:
    if theta is None:
        return np.zeros(n_fric)
    return np.asarray(theta, float)[model.num_base:].copy()


def _scales(prior_full: np.ndarray, nb: int, n_arm: int) -> np.ndarray:
    """s_k of the regularisation (module docstring)."""
    out = []
    for b in range(nb):
        pi = prior_full[10 * b:10 * b + 10]
        mass = max(abs(pi[0]), 1e-3)
        com = np.linalg.norm(pi[1:4]) / mass
        j = lc.pseudo_inertia(pi)
        moment = max(float(np.abs(np.linalg.eigvalsh(np.trace(j[:3, :3]) * np.eye(3)
                                                     - j[:3, :3])).max()), 1e-6)
        out.append(np.concatenate([[mass], np.full(3, mass * max(com, 0.05)), np.full(6, moment)]))
    out.append(np.maximum(np.abs(prior_full[10 * nb:10 * nb + n_arm]), ARMATURE_SCALE))
    return np.concatenate(out)
