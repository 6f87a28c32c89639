"""Gains of the OFT controllers, named by role, and the two-link presets of MATH.md §5."""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np

from ..errors import ConfigError


def _positive_vector(name: str, value, size: int | None) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if size is not None and arr.shape == (1,):
        arr = np.full(size, arr[0])
    if arr.ndim != 1 or (size is not None and arr.shape != (size,)):
        raise ConfigError(f"gain {name} = {np.asarray(value).tolist()} needs {size} values")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ConfigError(f"gain {name} = {arr.tolist()} must be finite and > 0")
    return arr


@dataclass(frozen=True)
class OFTGains:
    """Gains of τ = Y_d θ̂ + K_ϑ tanh(ϑ) + K_σ tanh(σ q̃) with ϑ̇ = B dq̃/dt − A tanh(ϑ).

    Attributes:
        k_damping: K_ϑ, N·m, per joint: amplitude of the saturated damping (filter) term.
        k_stiffness: K_σ, N·m, per joint: amplitude of the saturated proportional term.
        sigma: σ, 1/rad: slope of tanh(σ q̃) (stiffness near zero is σ·K_σ, N·m/rad).
        filter_pole: A, 1/s, per joint: decay rate of the velocity filter.
        filter_gain: B, per joint: input gain of the velocity filter.
        adaptation_gain: Γ, per parameter (diagonal), > 0.
        xi: ξ, weight of the tanh(ϑ) − tanh(σ q̃) term in the update law (0 < ξ).
    """

    k_damping: np.ndarray
    k_stiffness: np.ndarray
    sigma: float
    filter_pole: np.ndarray
    filter_gain: np.ndarray
    adaptation_gain: np.ndarray
    xi: float

    def validated(self, num_joints: int, num_parameters: int | None) -> "OFTGains":
        """A copy with every gain checked (> 0, finite) and broadcast to its size."""
        sigma = _positive_vector("sigma", self.sigma, 1)[0]
        xi = _positive_vector("xi", self.xi, 1)[0]
        return OFTGains(
            k_damping=_positive_vector("k_damping", self.k_damping, num_joints),
            k_stiffness=_positive_vector("k_stiffness", self.k_stiffness, num_joints),
            sigma=float(sigma),
            filter_pole=_positive_vector("filter_pole", self.filter_pole, num_joints),
            filter_gain=_positive_vector("filter_gain", self.filter_gain, num_joints),
            adaptation_gain=(self.adaptation_gain if num_parameters is None else
                             _positive_vector("adaptation_gain", self.adaptation_gain,
                                              num_parameters)),
            xi=float(xi))

    def scaled(self, **factors: float) -> "OFTGains":
        """A copy with some gains multiplied, e.g. ``scaled(adaptation_gain=10)``."""
        unknown = set(factors) - set(self.__dataclass_fields__)
        if unknown:
            raise ConfigError(f"unknown gain(s) {sorted(unknown)}; valid: "
                              f"{list(self.__dataclass_fields__)}")
        return replace(self, **{k: np.asarray(getattr(self, k)) * v for k, v in factors.items()})

    def to_dict(self) -> dict:
        """JSON-ready gains."""
        return {k: np.asarray(v).tolist() for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> "OFTGains":
        """Inverse of `to_dict`; unknown keys are rejected."""
        unknown = set(d) - set(cls.__dataclass_fields__)
        missing = set(cls.__dataclass_fields__) - set(d)
        if unknown or missing:
            raise ConfigError(f"gains: unknown keys {sorted(unknown)}, missing {sorted(missing)}; "
                              f"valid keys: {list(cls.__dataclass_fields__)}")
        return cls(**d)


_SEED_GAMMA = np.array([1.6, 2.5, 8.0, 10.0, 2.5])

TWO_LINK_PRESETS: dict[str, OFTGains] = {
    # As printed in the source write-up: does not settle from θ̂(0) = 0 within 20 s.
    "seed": OFTGains(k_damping=np.array([250.0, 250.0]), k_stiffness=np.array([10.0, 10.0]),
                     sigma=10.0, filter_pole=np.array([10.0, 10.0]),
                     filter_gain=np.array([10.0, 10.0]), adaptation_gain=_SEED_GAMMA, xi=0.05),
    # Retuned (MATH.md §5): settles below 1e-3 rad in < 5 s from θ̂(0) = 0.8 θ, never clipped.
    "recommended": OFTGains(k_damping=np.array([60.0, 10.0]), k_stiffness=np.array([60.0, 10.0]),
                            sigma=10.0, filter_pole=np.array([30.0, 30.0]),
                            filter_gain=np.array([90.0, 90.0]),
                            adaptation_gain=10 * _SEED_GAMMA, xi=0.2),
}
"""Gain presets of the two-link reference arm (5-parameter closed-form regressor)."""


def two_link_preset(name: str) -> OFTGains:
    """The `seed` or `recommended` gains of the two-link arm."""
    try:
        return TWO_LINK_PRESETS[name]
    except KeyError:
        raise ConfigError(f"unknown preset {name!r}; valid: {sorted(TWO_LINK_PRESETS)}") from None
