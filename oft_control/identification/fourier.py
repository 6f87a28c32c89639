"""Finite Fourier series trajectories (Swevers et al., IEEE T-RA 13(5), 1997) with analytic
derivatives to third order, and the trajectory CSV format ``t,q_<joint>,…``.

Per joint i, with base frequency ω_f (rad/s) and H harmonics k = 1 … H:

    q_i(t)  = q0_i + Σ_k [a_ik/(k ω_f) sin(k ω_f t) − b_ik/(k ω_f) (cos(k ω_f t) − 1)]
    q̇_i(t) = Σ_k [a_ik cos(k ω_f t) + b_ik sin(k ω_f t)]
    q̈_i(t) = Σ_k k ω_f [−a_ik sin(k ω_f t) + b_ik cos(k ω_f t)]
    q⃛_i(t) = −Σ_k (k ω_f)² [a_ik cos(k ω_f t) + b_ik sin(k ω_f t)]

so q(0) = q0 and the motion repeats every 2π/ω_f. It starts at rest (q̇(0) = q̈(0) = 0)
when Σ_k a_ik = 0 and Σ_k k b_ik = 0 (`FourierTrajectory.at_rest`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..trajectory import TrajectorySample


@dataclass(frozen=True)
class FourierTrajectory:
    """A finite Fourier series per joint (module docstring); implements the interface of
    `oft_control.trajectory` (`evaluate`, `to_dict`, `num_joints`, `offset`).

    Attributes:
        name: label.
        offset: q0 = q(0), rad (n,).
        base_frequency: ω_f, rad/s, > 0.
        sine: a, rad/s (n, H).
        cosine: b, rad/s (n, H).
    """

    name: str
    offset: np.ndarray
    base_frequency: float
    sine: np.ndarray
    cosine: np.ndarray

    def __post_init__(self) -> None:
        for attr in ("offset", "sine", "cosine"):
            object.__setattr__(self, attr, np.array(getattr(self, attr), dtype=float))
        n = self.offset.shape[0] if self.offset.ndim == 1 else -1
        if n < 1 or self.sine.ndim != 2 or self.sine.shape != self.cosine.shape \
                or self.sine.shape[0] != n:
            raise ConfigError(f"Fourier trajectory {self.name!r}: offset needs shape (n,), "
                              f"sine and cosine (n, H); got {self.offset.shape}, "
                              f"{self.sine.shape}, {self.cosine.shape}")
        w = float(self.base_frequency)
        if not (np.isfinite(w) and w > 0):
            raise ConfigError(f"Fourier trajectory {self.name!r}: base_frequency {w!r} rad/s "
                              f"must be a finite number > 0")
        object.__setattr__(self, "base_frequency", w)
        for attr in ("offset", "sine", "cosine"):
            if not np.all(np.isfinite(getattr(self, attr))):
                raise ConfigError(f"Fourier trajectory {self.name!r}: {attr} must be finite")

    @classmethod
    def at_rest(cls, name: str, offset, base_frequency: float, sine_free, cosine_free
                ) -> "FourierTrajectory":
        """A series that starts at rest: harmonics 2 … H given (n, H − 1), harmonic 1 set
        to a_i1 = −Σ_{k≥2} a_ik and b_i1 = −Σ_{k≥2} k b_ik."""
        a = np.atleast_2d(np.asarray(sine_free, float))
        b = np.atleast_2d(np.asarray(cosine_free, float))
        k = np.arange(2, a.shape[1] + 2)
        a1 = -a.sum(axis=1, keepdims=True)
        b1 = -(b * k).sum(axis=1, keepdims=True)
        return cls(name, offset, base_frequency, np.hstack([a1, a]), np.hstack([b1, b]))

    @property
    def num_joints(self) -> int:
        """Number of joints n."""
        return self.offset.shape[0]

    @property
    def period(self) -> float:
        """2π/ω_f, s."""
        return 2 * np.pi / self.base_frequency

    def evaluate(self, t) -> TrajectorySample:
        """Position and its first three time derivatives at time(s) t (s)."""
        t_arr = np.asarray(t, dtype=float)
        tt = np.atleast_1d(t_arr)[:, None, None]                      # (T, 1, 1)
        w = self.base_frequency * np.arange(1, self.sine.shape[1] + 1)  # (H,)
        sin, cos = np.sin(w * tt), np.cos(w * tt)                     # (T, 1, H)
        a, b = self.sine[None], self.cosine[None]                     # (1, n, H)
        q = self.offset + (a / w * sin - b / w * (cos - 1)).sum(-1)
        qd = (a * cos + b * sin).sum(-1)
        qdd = (w * (-a * sin + b * cos)).sum(-1)
        qddd = -(w ** 2 * (a * cos + b * sin)).sum(-1)
        if t_arr.ndim == 0:
            return TrajectorySample(q[0], qd[0], qdd[0], qddd[0])
        return TrajectorySample(q, qd, qdd, qddd)

    def to_dict(self) -> dict:
        """A JSON-ready description (`from_dict` inverts it)."""
        return {"type": "fourier", "name": self.name, "offset": self.offset.tolist(),
                "base_frequency": self.base_frequency, "sine": self.sine.tolist(),
                "cosine": self.cosine.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> "FourierTrajectory":
        """Inverse of `to_dict`."""
        return cls(d["name"], d["offset"], d["base_frequency"], d["sine"], d["cosine"])


def write_trajectory_csv(path, trajectory, joint_names, duration: float,
                         rate_hz: float = 1000.0) -> Path:
    """Write q_d(t) on [0, duration] at `rate_hz` as CSV ``t,q_<joint>,…`` (rad); a new file
    only (an existing one is refused), which appears only when complete."""
    path = Path(path)
    if path.exists():
        raise ConfigError(f"{path} exists; oft writes a trajectory only to a new file",
                          where=str(path))
    names = list(joint_names)
    if len(names) != trajectory.num_joints:
        raise ConfigError(f"{len(names)} joint names for a {trajectory.num_joints}-joint "
                          f"trajectory")
    t = np.arange(int(round(duration * rate_hz)) + 1) / rate_hz
    table = np.column_stack([t, trajectory.evaluate(t).q])
    tmp = path.with_name(f".{path.name}.partial")
    np.savetxt(tmp, table, delimiter=",", header=",".join(["t"] + [f"q_{j}" for j in names]),
               comments="", fmt="%.12g")
    os.replace(tmp, path)
    return path


def read_trajectory_csv(path, joint_names) -> tuple[np.ndarray, np.ndarray]:
    """(t (N,), q (N, n)) of a trajectory CSV for the joints `joint_names` (in that order)."""
    path = Path(path)
    with path.open() as fh:
        header = [h.strip() for h in fh.readline().strip().split(",")]
    want = ["t"] + [f"q_{j}" for j in joint_names]
    missing = [c for c in want if c not in header]
    if missing:
        raise ConfigError(f"line 1: missing column(s) {missing} (header {header})",
                          where=str(path))
    table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    cols = [header.index(c) for c in want]
    return table[:, cols[0]], table[:, cols[1:]]
