"""Gains for an n-joint arm from its torque margins, capped by inertia (docs/theory.md §4) and,
when the controller is sampled, by the stability bound of the sampled loop (§8)."""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..blas_threads import one_blas_thread
from ..errors import ConfigError
from .bound_cache import remembered
from .gains import OFTGains
from .stability import ArmPostures, SampledLoop, adaptation_bound, arm_stability_bound

log = logging.getLogger(__name__)

WARN_MARGIN = 2.0
"""g* below which `check_sampled_gains` warns (below 1 it refuses): the arms that diverged
sampled at 1 kHz had g* ≤ 1.4, tuned presets that track well have g* ≥ 3.3 (docs/survey.md)."""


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
        stability_margin: gain margin g_m ≥ 1 the sizing keeps in the sampled loop
            (docs/theory.md §8): when the controller is sampled, the gains are lowered (the
            joints of the fastest mode first) until the whole arm's linearised sampled loop
            stays stable with every K_ϑ,i, K_σ,i multiplied by g_m, on every posture the
            trajectory visits. 4 leaves room for what the bound leaves out (quantization, the
            tanh's, the posture's motion; the adaptive law has its own margin below);
            `check_sampled_gains` warns below `WARN_MARGIN`.
        adaptation_margin: gain margin g_Γ ≥ 1 on Γ alone the sizing keeps in the sampled loop
            with the whole adaptive law (docs/theory.md §8): when the controller is sampled and
            the postures carry the regressor, the Γ_k of the parameters that carry the fastest
            mode are lowered until every Γ_k could be multiplied by g_Γ before that loop loses
            stability. With Γ sized only by §4, the arms that diverged or did not settle at
            1 kHz had g*_Γ ≤ 0.97, those that settled ≥ 1.2; 2 settles z1 too (docs/survey.md).
    """

    share: float = 0.25
    omega: float = 80.0
    sigma: float = 10.0
    filter_pole: float = 30.0
    filter_gain: float = 90.0
    xi: float = 0.2
    gamma_scale: float = 10.0
    gamma_floor: float = 1e-3
    stability_margin: float = 4.0
    adaptation_margin: float = 2.0

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ConfigError(f"gain sizing {name} = {value!r} must be a finite number > 0")
        if self.share > 0.5:
            raise ConfigError(f"gain sizing share = {self.share} must be ≤ 0.5 (K_ϑ + K_σ "
                              f"would exceed the torque margin)")
        for name in ("stability_margin", "adaptation_margin"):
            if getattr(self, name) < 1:
                raise ConfigError(f"gain sizing {name} = {getattr(self, name)} must be ≥ 1 (a "
                                  f"factor on the gains at the stability limit)")


def margin_sized_gains(torque_limit, peak_required_torque, inertia_diagonal, theta_nominal,
                       sizing: GainSizing | None = None, loop: SampledLoop | None = None,
                       postures: ArmPostures | None = None) -> OFTGains:
    """Per-joint OFT gains from the torque margin, capped by inertia (docs/theory.md §4) and,
    with a sampled `loop`, lowered into the sampled-data bound with the margin g_m (§8).

    Args:
        torque_limit (array_like): τ^max per joint, N·m (n,).
        peak_required_torque (array_like): sup_t |τ_d,i| along the desired trajectory, N·m (n,); must be
            below the limit (check feasibility first).
        inertia_diagonal (array_like): M_ii at the home posture, kg·m² (or kg for prismatic joints) (n,).
        theta_nominal (array_like): nominal parameters θ (p,), to scale the adaptation gain Γ.
        sizing: the sizing rules (default `GainSizing()`).
        loop: the sampler (None: continuous time, no sampled-data bound).
        postures: the plant's inverse inertias along the trajectory (`ArmPostures.along`),
            needed with `loop`; with the regressor along them (`ArmPostures.with_regressor`)
            Γ is sized within the adaptive loop's bound too (`scale_adaptation_to_margin`).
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
    n = limit.size
    if loop is not None:
        if postures is None or postures.inverse_inertia.shape[1:] != (n, n):
            raise ConfigError(f"sampled sizing needs the arm's postures ({n} × {n} inverse "
                              f"inertias along the trajectory: ArmPostures.along)")
        floor = s.gamma_floor * (theta.max() if theta.size and theta.max() > 0 else 1.0)
        trial = OFTGains(k_damping=k, k_stiffness=k, sigma=s.sigma,
                         filter_pole=np.full(n, s.filter_pole),
                         filter_gain=np.full(n, s.filter_gain),
                         adaptation_gain=s.gamma_scale * np.maximum(theta, floor), xi=s.xi)
        feedback = ArmPostures(postures.times, postures.inverse_inertia)   # K first, then Γ
        sized = _scaled(trial, scale_to_margin(trial, feedback, loop, s.stability_margin))
        if postures.regressor is None:
            return sized
        return _scaled(sized, 1.0, scale_adaptation_to_margin(sized, postures, loop,
                                                               s.adaptation_margin))
    floor = s.gamma_floor * (theta.max() if theta.size and theta.max() > 0 else 1.0)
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


@remembered()
@one_blas_thread
def scale_to_margin(gains, postures: ArmPostures, loop: SampledLoop, margin: float
                    ) -> np.ndarray:
    """Factors ≤ 1 per joint on (K_ϑ,i, K_σ,i) that give validated OFT gains the gain margin
    `margin` in the whole arm's sampled loop (docs/theory.md §8; all ones when they have it).
    The joints that carry the fastest mode of M⁻¹ diag(K_ϑB + K_σσ) are lowered first (joint
    i's gains divided by ρ^(v_i²/max v²), ρ the mode's λ over its target λ·g*/g_m, v the
    mode shape at its worst posture), then a uniform factor makes the exact bound hold."""
    n = len(np.atleast_1d(gains.k_damping))
    scale = np.ones(n)
    bound = arm_stability_bound(gains, postures, loop)
    if bound.factor >= margin:
        return scale
    weight = (np.asarray(gains.k_damping, float) * np.asarray(gains.filter_gain, float)
              + np.asarray(gains.k_stiffness, float) * float(gains.sigma))
    target = postures.fastest_mode(weight)[0] * bound.factor / margin
    for _ in range(40):
        lam, _, joint, _ = postures.fastest_mode(scale * weight)
        if lam <= target * 1.001:
            break
        scale = scale * (target / lam) ** (joint / joint.max())
    bound = arm_stability_bound(_scaled(gains, scale), postures, loop)
    if bound.factor < margin:
        scale = scale * bound.factor / margin
    return scale


@remembered()
@one_blas_thread
def scale_adaptation_to_margin(gains, postures: ArmPostures, loop: SampledLoop, margin: float,
                               steps: int = 12) -> np.ndarray:
    """Factors ≤ 1 per parameter on Γ that give validated OFT gains the margin `margin` on Γ
    alone in the sampled loop with the whole adaptive law (`stability.adaptation_bound`,
    docs/theory.md §8; all ones when they have it, or without a regressor). The parameters
    that carry the fastest mode at the worst posture are lowered first (Γ_k divided by
    ρ^(s_k/max s), ρ = g_Γ/g*_Γ, s_k the parameter's share Γ_k (Y_kᵀv)² of the mode); a last
    uniform factor g*_Γ/g_Γ makes the bound hold exactly (g*_Γ is a factor on every Γ_k)."""
    p = postures.regressor.shape[2] if postures.regressor is not None else 0
    gamma = np.atleast_1d(np.asarray(gains.adaptation_gain, float))
    if p == 0 or gamma.size not in (1, p):
        return np.ones(max(gamma.size, 1))
    scale = np.ones(p)
    for _ in range(steps):
        bound = adaptation_bound(_scaled(gains, 1.0, scale), postures, loop)
        if bound.factor >= margin:
            return scale
        share = bound.participation
        if share.size != p or share.max() <= 0:
            break
        scale = scale * (bound.factor / margin) ** (share / share.max())
    bound = adaptation_bound(_scaled(gains, 1.0, scale), postures, loop)
    if bound.factor < margin:
        scale = scale * bound.factor / margin
    return scale


def _scaled(gains, k_scale, g_scale=None):
    from dataclasses import replace
    out = replace(gains, k_damping=np.asarray(gains.k_damping, float) * k_scale,
                  k_stiffness=np.asarray(gains.k_stiffness, float) * k_scale)
    if g_scale is not None:
        gamma = np.atleast_1d(np.asarray(gains.adaptation_gain, float))
        out = replace(out, adaptation_gain=np.broadcast_to(gamma, g_scale.shape) * g_scale)
    return out


def check_sampled_gains(gains, postures: ArmPostures, loop: SampledLoop, joint_names,
                        source: str = "the gains", margin: float | None = None):
    """The `LoopBound` of validated OFT gains in the arm's sampled loop (docs/theory.md §8),
    checked before a run: `ConfigError` when the linearised sampled loop is unstable
    (g* < 1), a logged warning when it keeps less than the gain margin (default
    `WARN_MARGIN`). The message names the joints of the fastest mode, the
    bound and what to change (the gains, ``--sample-rate``, ``oft tune``). `source` says where
    the gains came from (e.g. ``--gain``, a preset file)."""
    g_m = WARN_MARGIN if margin is None else float(margin)
    bound = arm_stability_bound(gains, postures, loop)
    if bound.factor < 1.0:
        raise ConfigError(_bound_message(gains, postures, loop, joint_names, bound, source, g_m,
                                         "is unstable"),
                          value=round(bound.factor, 3), valid=f"g* ≥ {g_m:g}")
    if bound.factor < g_m * 0.99:      # 1 %: the bisection's tolerance (sized gains pass)
        log.warning("%s", _bound_message(gains, postures, loop, joint_names, bound, source, g_m,
                                         f"keeps less than the gain margin {g_m:g}"))
    return bound


def warn_adaptation_bound(gains, postures: ArmPostures, loop: SampledLoop, parameter_names,
                          source: str = "the gains"):
    """The adaptive law's `LoopBound` (`stability.adaptation_bound`, docs/theory.md §8) of
    validated OFT gains along `postures` (with the model's regressor), checked before a
    sampled run: a logged warning when g*_Γ < 1 — the linearised loop with the whole adaptive
    law is unstable (the arms measured so diverged or did not settle) — naming the parameters
    that carry its fastest mode and what to change."""
    bound = adaptation_bound(gains, postures, loop)
    if bound.factor >= 1.0:
        return bound
    share = bound.participation
    top = [int(k) for k in np.argsort(share)[::-1][:3] if share[k] >= 0.05]
    names = ", ".join(f"{parameter_names[k]} ({100 * share[k]:.0f} %)" for k in top)
    log.warning("%s: the adaptive law's loop sampled at %g Hz is unstable (docs/theory.md §8): "
                "it is stable up to %.3g× these Γ, and its fastest mode, at the posture of t = "
                "%.2f s, is carried by the parameters %s. Lower Γ (--gain adaptation_gain=…; "
                "all Γ × %.2g keep the margin %g), sample faster (--sample-rate), or re-tune at "
                "this rate (oft tune … --sample-rate %g)", source, 1.0 / loop.period,
                bound.factor, bound.time, names or "(none above 5 %)",
                bound.factor / GainSizing.adaptation_margin, GainSizing.adaptation_margin,
                1.0 / loop.period)
    return bound


@one_blas_thread
def required_sample_rate(gains, postures: ArmPostures, loop: SampledLoop,
                         margin: float) -> float:
    """The lowest sample rate, Hz, at which these gains keep the gain margin `margin` (the
    delay stays `loop.delay_samples` samples; found to 1 %); 1e7 Hz when none below that
    does. With `margin` 1 it is the rate at which the arm's sampled loop loses stability."""
    def factor(rate: float) -> float:
        at = SampledLoop(1.0 / rate, loop.delay_samples, loop.actuator_time_constant)
        return arm_stability_bound(gains, postures, at).factor

    lo = hi = 1.0 / loop.period
    if factor(hi) < margin:
        while factor(hi) < margin:
            lo, hi = hi, hi * 2.0
            if hi > 1e7:
                return 1e7
    else:
        while factor(lo) >= margin:
            lo, hi = lo / 2.0, lo
            if lo < 1e-3:
                return float(hi)
    while hi / lo > 1.01:
        mid = np.sqrt(lo * hi)
        lo, hi = (lo, mid) if factor(mid) >= margin else (mid, hi)
    return float(hi)


def _bound_message(gains, postures, loop, names, bound, source, g_m, verdict) -> str:
    rate = 1.0 / loop.period
    where = f"{rate:g} Hz" + (f" with {loop.delay_samples} samples of delay"
                              if loop.delay_samples else "")
    k = int(np.argmin(np.abs(postures.times - bound.time)))
    m_eff = 1.0 / np.diag(postures.inverse_inertia[k])
    order = np.argsort(bound.participation)[::-1]
    shares = [int(i) for i in order if bound.participation[i] >= 0.1][:4]
    joints = ", ".join(f"{names[i]} ({100 * bound.participation[i]:.0f} %, K_ϑ = "
                       f"{float(gains.k_damping[i]):.3g}, K_σ = {float(gains.k_stiffness[i]):.3g}"
                       f" N·m, effective inertia {m_eff[i]:.3g} kg·m²)" for i in shares)
    safe = _scaled(gains, scale_to_margin(gains, postures, loop, g_m))
    need = required_sample_rate(gains, postures, loop, g_m)

    def vec(v) -> str:
        return ",".join(f"{x:.4g}" for x in v)
    return (f"{source}: the sampled loop at {where} {verdict} (docs/theory.md §8): it is stable "
            f"up to {bound.factor:.3g}× these K_ϑ, K_σ, and its fastest mode, at the posture "
            f"of t = {bound.time:.2f} s, moves joints {joints}. Change one of: lower the gains "
            f"to keep the margin {g_m:g} (--gain k_damping={vec(safe.k_damping)} --gain "
            f"k_stiffness={vec(safe.k_stiffness)}; or gains.<name> in an experiment or preset "
            f"file), sample faster (--sample-rate {need:.0f} or more, [sensor] "
            f"sample_rate_hz), or re-tune at this rate (oft tune … --sample-rate {rate:g})")
