"""Physically consistent link inertias through the log-Cholesky parametrisation of the
pseudo-inertia (Rucker & Wensing, IEEE RA-L 7(2), 2022).

A body's standard parameters π = (m, m c, I_o) (I_o: rotational inertia about the joint
origin, Pinocchio's order xx, xy, yy, xz, yz, zz) define the 4 × 4 pseudo-inertia

    J = [[Σ, h], [hᵀ, m]],  Σ = ½ tr(I_o) 1 − I_o,  h = m c,

and π is the inertia of some positive mass density exactly when J ≻ 0 (Wensing, Kim,
Slotine, IEEE RA-L 2018), which implies m > 0, I_c ≻ 0 and the triangle inequalities of
the principal moments. Any 10 real numbers x = (α, d₁, d₂, d₃, s₁₂, s₂₃, s₁₃, t₁, t₂, t₃)
give such a J = U Uᵀ with

    U = e^α [[e^{d₁}, s₁₂, s₁₃, t₁], [0, e^{d₂}, s₂₃, t₂], [0, 0, e^{d₃}, t₃], [0, 0, 0, 1]],

so an unconstrained least-squares problem in x has physically consistent solutions only.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError

_XX, _XY, _YY, _XZ, _YZ, _ZZ = range(4, 10)


def pseudo_inertia(pi) -> np.ndarray:
    """J (4 × 4) of one body's standard parameters π (10,)."""
    pi = np.asarray(pi, float)
    inertia = np.array([[pi[_XX], pi[_XY], pi[_XZ]],
                        [pi[_XY], pi[_YY], pi[_YZ]],
                        [pi[_XZ], pi[_YZ], pi[_ZZ]]])
    j = np.zeros((4, 4))
    j[:3, :3] = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    j[:3, 3] = j[3, :3] = pi[1:4]
    j[3, 3] = pi[0]
    return j


def parameters_of(j) -> np.ndarray:
    """π (10,) of a pseudo-inertia J (inverse of `pseudo_inertia`)."""
    j = np.asarray(j, float)
    sigma = 0.5 * (j[:3, :3] + j[:3, :3].T)
    inertia = np.trace(sigma) * np.eye(3) - sigma
    return np.array([j[3, 3], *j[:3, 3], inertia[0, 0], inertia[0, 1], inertia[1, 1],
                     inertia[0, 2], inertia[1, 2], inertia[2, 2]])


def from_log_cholesky(x) -> np.ndarray:
    """π (10,) of log-Cholesky coordinates x (10,) (module docstring)."""
    alpha, d1, d2, d3, s12, s23, s13, t1, t2, t3 = np.asarray(x, float)
    u = np.exp(alpha) * np.array([[np.exp(d1), s12, s13, t1],
                                  [0.0, np.exp(d2), s23, t2],
                                  [0.0, 0.0, np.exp(d3), t3],
                                  [0.0, 0.0, 0.0, 1.0]])
    return parameters_of(u @ u.T)


def from_log_cholesky_many(x) -> np.ndarray:
    """π (B, 10) of B bodies' log-Cholesky coordinates x (B, 10), vectorised."""
    x = np.atleast_2d(np.asarray(x, float))
    alpha, d1, d2, d3, s12, s23, s13, t1, t2, t3 = x.T
    zero, one = np.zeros_like(alpha), np.ones_like(alpha)
    u = np.exp(np.minimum(alpha, 50.0))[:, None, None] * np.stack([
        np.stack([np.exp(np.minimum(d1, 50.0)), s12, s13, t1], -1),
        np.stack([zero, np.exp(np.minimum(d2, 50.0)), s23, t2], -1),
        np.stack([zero, zero, np.exp(np.minimum(d3, 50.0)), t3], -1),
        np.stack([zero, zero, zero, one], -1)], axis=1)
    j = u @ np.swapaxes(u, 1, 2)
    sigma = j[:, :3, :3]
    tr = np.trace(sigma, axis1=1, axis2=2)
    inertia = tr[:, None, None] * np.eye(3) - sigma
    return np.stack([j[:, 3, 3], j[:, 0, 3], j[:, 1, 3], j[:, 2, 3], inertia[:, 0, 0],
                     inertia[:, 0, 1], inertia[:, 1, 1], inertia[:, 0, 2], inertia[:, 1, 2],
                     inertia[:, 2, 2]], axis=-1)


def log_cholesky_jacobian(x, step: float = 1e-6) -> np.ndarray:
    """dπ/dx (B, 10, 10) of B bodies, central differences of `from_log_cholesky_many`."""
    x = np.atleast_2d(np.asarray(x, float))
    out = np.empty((x.shape[0], 10, 10))
    for k in range(10):
        e = np.zeros(10)
        e[k] = step
        out[:, :, k] = (from_log_cholesky_many(x + e) - from_log_cholesky_many(x - e)) / (2 * step)
    return out


def to_log_cholesky(pi, floor: float = 1e-9) -> np.ndarray:
    """Log-Cholesky coordinates x of a body's π; J must be positive definite (a body that is
    only semi-definite, e.g. a point mass or a massless link, is lifted by `floor` · 1)."""
    j = pseudo_inertia(pi)
    if not np.all(np.isfinite(j)):
        raise ConfigError(f"inertial parameters {np.asarray(pi).tolist()} are not finite")
    lam = np.linalg.eigvalsh(j).min()
    if lam <= floor:
        j = j + (floor - lam + floor) * np.eye(4)
    flip = np.eye(4)[::-1]                 # J = U Uᵀ, U upper ⇔ flip J flip = L Lᵀ, L lower
    u = flip @ np.linalg.cholesky(flip @ j @ flip) @ flip
    scale = u[3, 3]
    u = u / scale
    return np.array([np.log(scale), np.log(u[0, 0]), np.log(u[1, 1]), np.log(u[2, 2]),
                     u[0, 1], u[1, 2], u[0, 2], u[0, 3], u[1, 3], u[2, 3]])


def consistency_margin(pi) -> float:
    """Smallest eigenvalue of J, kg·m² (> 0: physically consistent)."""
    return float(np.linalg.eigvalsh(pseudo_inertia(pi)).min())
