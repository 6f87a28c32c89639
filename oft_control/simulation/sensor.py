"""How the controller sees the arm: sampling, encoder quantization, noise, delay.

The default `SensorModel()` is ideal continuous-time feedback: the controller is evaluated at
every RK4 stage on the exact q. With `sample_rate_hz` set, the controller runs at that rate on
held measurements and its torque is held (zero-order hold) between samples:

* the sample instants are t_j = j·T_s (T_s = 1/f_s); the RK4 step is T_s/m for a whole number
  m of steps per sample (a `dt` that does not divide T_s is reduced to T_s/⌈T_s/dt⌉), so the
  integration restarts exactly at every sample instant;
* the reading at t_j is y_j = Q(q(t_j)) + n_j: Q rounds to the encoder resolution 2π/counts
  (round half to even), n_j ~ N(0, noise_std²) per joint, drawn from
  ``numpy.random.default_rng(seed)`` in sample order (row j, joint order);
* with a delay of d samples the controller at t_j gets y_{j−d} (y_0 while j < d);
* τ_j = τ(t_j, y_{j−d}, z(t_j)) is held (ZOH) over [t_j, t_j + T_s); the controller state z is
  integrated over that period by the RK4 substeps with the measurement held and — by default
  (`SimulationOptions.hold_reference`), as in a digital controller — its reference sampled at
  t_j and held too: a zero-order-hold discretisation of the controller's ODE.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..errors import ConfigError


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
        return quantize(q, self.quantization_step or 0.0)

    @property
    def quantization_step(self) -> float | None:
        """Encoder resolution 2π/counts, rad (None when exact)."""
        if self.encoder_counts_per_rev is None:
            return None
        return 2 * np.pi / self.encoder_counts_per_rev

    def steps_per_sample(self, dt: float) -> tuple[int, float]:
        """(m, dt_eff): m RK4 steps of dt_eff = T_s/m per sample period, dt_eff ≤ dt (s).

        m = ⌈T_s/dt⌉ (with a relative tolerance of 1e-9, so dt = T_s/m exactly gives m).
        """
        if self.sample_rate_hz is None:
            raise ConfigError("steps_per_sample needs sample_rate_hz (continuous-time sensor)")
        period = 1.0 / self.sample_rate_hz
        ratio = period / dt * (1 - 1e-9)
        if not ratio < 1e15:           # a period of 1e15 steps or more (or inf): no run has it
            raise ConfigError(f"sample_rate_hz = {self.sample_rate_hz:g} Hz is a sample period "
                              f"of {period:.3g} s = {period / dt:.3g} steps of {dt:g} s; that "
                              f"is longer than any run (raise the sample rate)",
                              value=self.sample_rate_hz)
        m = max(1, int(np.ceil(ratio)))
        return m, period / m

    def to_dict(self) -> dict:
        """JSON-ready copy."""
        return asdict(self)


def quantize(q: np.ndarray, step: float) -> np.ndarray:
    """Round q (rad) to multiples of `step` (round half to even; identity for step 0)."""
    return np.round(q / step) * step if step else q


class MeasurementNoise:
    """The seeded noise n_j of one sensor or of a batch (one seed per member), in blocks.

    Member b draws ``default_rng(seeds[b]).standard_normal((block, n))`` block after block, so
    its sequence does not depend on the block size or on the other members (a batch member
    sees exactly the noise of its single run).

    Args:
        sensor: the sensor model (its `noise_std_rad`; its `seed` when `seeds` is None).
        num_joints: n.
        seeds (Sequence[int] | None): one seed per batch member (None: a single sensor with ``sensor.seed``).
        block: samples drawn per refill.
    """

    def __init__(self, sensor: SensorModel, num_joints: int, seeds=None, block: int = 1024) -> None:
        self.std = float(sensor.noise_std_rad)
        self.seeds = [int(sensor.seed)] if seeds is None else [int(s) for s in seeds]
        self.generators = [np.random.default_rng(s) for s in self.seeds]
        self.block = int(block)
        self.num_joints = int(num_joints)
        self.start = -self.block
        self.values = np.zeros((self.block, len(self.seeds), self.num_joints))

    def sample(self, j: int) -> np.ndarray:
        """n_j of every member, rad, shape (B, n) (zeros when noise_std_rad = 0)."""
        if j < self.start or j >= self.start + self.block:
            if j != self.start + self.block:
                raise ConfigError(f"noise samples are drawn in order: asked for {j} after "
                                  f"{self.start + self.block - 1}")
            self.refill()
        return self.values[j - self.start]

    def refill(self) -> None:
        """Draw the next block of every member."""
        self.start += self.block
        if self.std > 0:
            for b, rng in enumerate(self.generators):
                self.values[:, b, :] = self.std * rng.standard_normal((self.block, self.num_joints))
