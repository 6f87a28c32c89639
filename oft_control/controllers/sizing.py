"""Gains for an n-joint arm from its torque margins, capped by inertia (docs/theory.md §4)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from .gains import OFTGains


@dataclass(frozen=True)
class GainSizing:
    """How `margin_sized_gains` sizes the gains of an n-joint arm (docs/theory.md §4).

    Attributes:
        share: K_ϑ,i = K_σ,i = share · (τ_i^max − sup_t |τ_d,i|); 0.25 each leaves half the
            margin for the feedforward's error Y_d (θ̂ − θ).
        omega: ω, rad/s, of the inertia cap K_i ≤ M_ii(q_home) ω² / (B_i + σ) (the filter mode
            √(K(B+σ)/M) must stay well below the sampling rate; 60–100 rad/s at 1 kHz).
        sigma, filter_pole, filter_gain, xi: σ (1/rad), A (1/s), B, ξ shared by all joints.
        gamma_scale, gamma_floor: Γ_i = gamma_scale · max(|θ_i|, gamma_floor · max_k |θ_k|)
            for the nominal parameters θ (the floor covers parameters that are zero).
    """

    share: float = 0.25
    omega: float = 80.0
    sigma: float = 10.0
    filter_pole: float = 30.0
    filter_gain: float = 90.0
    xi: float = 0.2
    gamma_scale: float = 10.0
    gamma_floor: float = 1e-3

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ConfigError(f"gain sizing {name} = {value!r} must be a finite number > 0")
        if self.share > 0.5:
            raise ConfigError(f"gain sizing share = {self.share} must be ≤ 0.5 (K_ϑ + K_σ "
                              f"would exceed the torque margin)")


def margin_sized_gains(torque_limit, peak_required_torque, inertia_diagonal, theta_nominal,
                       sizing: GainSizing | None = None) -> OFTGains:
    """Per-joint OFT gains from the torque margin, capped by inertia (docs/theory.md §4).

    Args:
        torque_limit (array_like): τ^max per joint, N·m (n,).
        peak_required_torque (array_like): sup_t |τ_d,i| along the desired trajectory, N·m (n,); must be
            below the limit (check feasibility first).
        inertia_diagonal (array_like): M_ii at the home posture, kg·m² (or kg for prismatic joints) (n,).
        theta_nominal (array_like): nominal parameters θ (p,), to scale the adaptation gain Γ.
        sizing: the sizing rules (default `GainSizing()`).
    """
    s = sizing or GainSizing()
    limit = np.asarray(torque_limit, dtype=float)
    peak = np.asarray(peak_required_torque, dtype=float)
    m_ii = np.asarray(inertia_diagonal, dtype=float)
    theta = np.abs(np.asarray(theta_nominal, dtype=float))
    if not (limit.shape == peak.shape == m_ii.shape and limit.ndim == 1):
        raise ConfigError(f"torque limit, peak torque and inertia diagonal need one value per "
                          f"joint; got shapes {limit.shape}, {peak.shape}, {m_ii.shape}")
    margin = torque_margin(limit, peak)
    if np.any(m_ii <= 0):
        raise ConfigError(f"inertia diagonal {m_ii.tolist()} must be > 0")
    cap = inertia_cap(m_ii, s.omega, s.filter_gain, s.sigma)
    k = np.minimum(s.share * margin, cap)
    floor = s.gamma_floor * (theta.max() if theta.size and theta.max() > 0 else 1.0)
    n = limit.size
    return OFTGains(k_damping=k.copy(), k_stiffness=k.copy(), sigma=s.sigma,
                    filter_pole=np.full(n, s.filter_pole), filter_gain=np.full(n, s.filter_gain),
                    adaptation_gain=s.gamma_scale * np.maximum(theta, floor), xi=s.xi)


def inertia_cap(inertia_diagonal, omega: float, filter_gain, sigma: float) -> np.ndarray:
    """The largest K_ϑ,i, K_σ,i that keep the filter mode below ω: M_ii ω² / (B_i + σ), N·m
    (M_ii in kg·m², ω in rad/s, B_i and σ in 1/s)."""
    return np.asarray(inertia_diagonal, dtype=float) * omega ** 2 / (filter_gain + sigma)


def torque_margin(torque_limit, peak_required_torque) -> np.ndarray:
    """τ_i^max − sup_t |τ_d,i| per joint, N·m; `ConfigError` naming the joints without margin."""
    limit = np.asarray(torque_limit, dtype=float)
    peak = np.asarray(peak_required_torque, dtype=float)
    margin = limit - peak
    if np.any(margin <= 0):
        bad = np.flatnonzero(margin <= 0)
        raise ConfigError(f"no torque margin on joints {bad.tolist()}: the trajectory needs "
                          f"{peak[bad].round(2).tolist()} N·m of {limit[bad].round(2).tolist()}")
    return margin


@dataclass(frozen=True)
class FrictionGainSizing:
    """How `friction_adaptation_gains` sizes Γ of the friction columns.

    Attributes:
        share: fraction of the torque margin τ_i^max − sup|τ_d,i| a friction term may take
            (0.5: the half that `GainSizing` leaves to the feedforward error Y_d (θ̂ − θ)).
        gamma_scale: Γ = gamma_scale · θ_bound, the form of the rule `GainSizing` uses for
            the rigid parameters (Γ_k = 10 · |θ_k|) with the bound of each coefficient in
            place of |θ_k|. The default 20 was chosen on the two-link arm (T1, CICESE friction,
            scripts/friction_two_link_reference.py): scale 10 settled in 11.3 s from
            θ̂_f(0) = 0, scale 15 in 6.2 s, scale 20 in 6.1 s (see `friction_adaptation_gains`).
    """

    share: float = 0.5
    gamma_scale: float = 20.0

    def __post_init__(self) -> None:
        for name in ("share", "gamma_scale"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ConfigError(f"friction gain sizing {name} = {value!r} must be a finite "
                                  f"number > 0")
        if self.share > 1:
            raise ConfigError(f"friction gain sizing share = {self.share} must be ≤ 1 (a "
                              f"fraction of the torque margin)")


def friction_adaptation_gains(torque_limit, peak_required_torque, column_peaks,
                              sizing: FrictionGainSizing | None = None) -> np.ndarray:
    """Γ_f of the appended columns from the torque margins (docs/theory.md §7).

    Rule: a friction term cannot need more torque than the share of the margin left for
    the feedforward error, so column c of joint i (peak |Y_c,i| along the desired
    trajectory) has the coefficient bound

        θ_bound,c,i = share · (τ_i^max − sup_t |τ_d,i|) / sup_t |Y_c,i(t)|,

    and, as for the rigid parameters (Γ_k = 10 · |θ_k|), Γ_c,i = gamma_scale · θ_bound,c,i:
    Γ is proportional to the margin and inversely proportional to the column's magnitude.
    On the two-link arm, T1 over 20 s (limits (150, 15) N·m, rigid-body peaks (85.3, 8.62) N·m,
    margins (64.7, 6.38) N·m, sup|q̇_d| = (π/6, π/12) rad/s, sup tanh(q̇_d/0.01) = 1) the
    defaults give Γ_f = (1236, 244, 647, 64) for (f_v1, f_v2, f_c1, f_c2), within 2.5× of the
    team's measured set (500, 50, 500, 50). Closed-form reference (recommended gains, CICESE
    friction, θ̂(0) = 0.8 θ rigid, 20 s, RK4 1 ms): final error 4.1e-4 rad, settled 6.10 s from
    θ̂_f(0) = 0 (5.5e-4 rad, 6.03 s from θ̂_f(0) = 0.8 f); (500, 50, 500, 50): 6.33 s / 4.45 s;
    Γ_f ten times smaller: never settles, ten times larger: 18.4 s. The peak τ_d is the
    rigid-body one: the plant's friction is unknown when the gains are sized.

    Args:
        torque_limit: τ^max per joint, N·m (n,).
        peak_required_torque: sup_t |τ_d,i|, N·m (n,), below the limit.
        column_peaks: sup_t |Y_c,i| of each appended block, (k, n) in the regressor's block
            order (e.g. `friction_column_peaks`); units rad/s for viscous, 1 for Coulomb,
            rad/s² for rotor inertia.
        sizing: the rule's constants (default `FrictionGainSizing()`).
    Returns:
        Γ_f (k n,) in the regressor's column order (block by block, joints within a block).
    """
    s = sizing or FrictionGainSizing()
    limit = np.asarray(torque_limit, dtype=float)
    peak = np.asarray(peak_required_torque, dtype=float)
    cols = np.atleast_2d(np.asarray(column_peaks, dtype=float))
    if limit.ndim != 1 or peak.shape != limit.shape or cols.shape[-1] != limit.size:
        raise ConfigError(f"torque limit {limit.tolist()}, peak torque {peak.tolist()} and "
                          f"column peaks of shape {cols.shape} need one value per joint")
    margin = torque_margin(limit, peak)
    if not np.all(np.isfinite(cols)) or np.any(cols <= 0):
        raise ConfigError(f"column peaks {cols.tolist()} must be finite and > 0 (a column "
                          f"that stays zero along the trajectory cannot be adapted)")
    return (s.gamma_scale * s.share * margin / cols).ravel()
