"""How the controller sees the arm: sampling, encoder quantization, noise, delay.

The default `SensorModel()` is ideal continuous-time feedback: the controller is evaluated at
every RK4 stage on the exact q. With `sample_rate_hz` set, the controller runs at that rate on
held measurements and its torque is held (zero-order hold) between samples.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .errors import ConfigError


@dataclass(frozen=True)
class SensorModel:
    """Measurement and sampling model.

    Attributes:
        sample_rate_hz: controller rate f_s, Hz (None: continuous time).
        encoder_counts_per_rev: quantization of q to 2π/counts rad (None: exact).
        noise_std_rad: standard deviation of additive Gaussian measurement noise, rad.
        delay_samples: measurement delay, whole samples (needs `sample_rate_hz`).
        seed: seed of the noise generator.
    """

    sample_rate_hz: float | None = None
    encoder_counts_per_rev: int | None = None
    noise_std_rad: float = 0.0
    delay_samples: int = 0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.sample_rate_hz is not None and not (np.isfinite(self.sample_rate_hz)
                                                    and self.sample_rate_hz > 0):
            raise ConfigError(f"sample_rate_hz = {self.sample_rate_hz!r} must be > 0 (or None "
                              f"for continuous time)")
        if self.encoder_counts_per_rev is not None and (
                int(self.encoder_counts_per_rev) != self.encoder_counts_per_rev
                or self.encoder_counts_per_rev < 1):
            raise ConfigError(f"encoder_counts_per_rev = {self.encoder_counts_per_rev!r} must be "
                              f"a whole number ≥ 1 (or None for exact positions)")
        if not (np.isfinite(self.noise_std_rad) and self.noise_std_rad >= 0):
            raise ConfigError(f"noise_std_rad = {self.noise_std_rad!r} must be ≥ 0")
        if int(self.delay_samples) != self.delay_samples or self.delay_samples < 0:
            raise ConfigError(f"delay_samples = {self.delay_samples!r} must be a whole number ≥ 0")
        if self.delay_samples and self.sample_rate_hz is None:
            raise ConfigError("delay_samples needs sample_rate_hz (a delay counts whole samples)")
        if self.sample_rate_hz is None and (self.encoder_counts_per_rev or self.noise_std_rad):
            raise ConfigError("encoder quantization and noise need sample_rate_hz "
                              "(a sensor is read at sample instants)")

    @property
    def is_continuous(self) -> bool:
        """True for ideal continuous-time feedback."""
        return self.sample_rate_hz is None

    def quantize(self, q: np.ndarray) -> np.ndarray:
        """Round q (rad) to the encoder resolution 2π/counts (identity when exact)."""
        if self.encoder_counts_per_rev is None:
            return q
        step = 2 * np.pi / self.encoder_counts_per_rev
        return np.round(q / step) * step

    def to_dict(self) -> dict:
        """JSON-ready copy."""
        return asdict(self)
