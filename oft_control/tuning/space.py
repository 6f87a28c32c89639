"""The search space of `oft tune`: a few dimensionless numbers that map to `OFTGains` which
satisfy, by construction, the conditions of docs/theory.md §4 that can be checked before a run.

Enforced conditions (each holds for every point of the space, not only the optimum):

* **No-saturation margin** (§4): with margin_i = τ_i^max − sup_t |τ_d,i| (N·m),
  K_ϑ,i + K_σ,i ≤ k_total · margin_i ≤ margin_i. The feedforward Y_d θ̂ is then the only term
  that can push sat(τ) into clipping; whether it does is judged by the objective (any clipped
  member is heavily penalised, `objective.score`).
* **Inertia cap** (§4, `sizing.margin_sized_gains`): K_ϑ,i, K_σ,i ≤ M_ii(q_0) ω² / (B + σ),
  which keeps the filter mode √(K(B+σ)/M) below ω. ω is searched (cap_omega, 40–250 rad/s;
  the sizing's default is 80): a light wrist joint (the Panda's joint 7, M_77 ≈ 0.007 kg·m²)
  gets K ≈ 0.35 N·m at 80 rad/s and tracks within a hair of 1e-3 rad; 250 rad/s keeps
  ω·T_s ≤ 0.25 at a 1 kHz sampling rate.
* **Filter and update gains** (§4): B = b_over_sigma · σ with b_over_sigma > 1, so B > σ; and
  ξ = xi_fraction · min_i A_i/B_i with xi_fraction < 1, so ξ < min A/B.
* Γ = gamma_scale · Γ_sized: one global factor on the margin-sized Γ (Γ_i ∝ |θ_i|, §4), plus
  gamma_friction on the friction columns' margin-sized Γ when friction is adapted (§7). Both
  are searched on a log scale; Γ > 0 always.

K_ϑ and K_σ are shared fractions of each joint's own margin (k_total, k_split), and A, B, σ,
ξ, ω are shared by all joints: the dimension stays 8 (9 with friction) whatever the arm.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..controllers.gains import OFTGains
from ..controllers.sizing import inertia_cap
from ..errors import ConfigError


@dataclass(frozen=True)
class Dimension:
    """One searched number: its range [low, high] and whether it is searched on a log scale."""

    name: str
    low: float
    high: float
    log: bool
    doc: str

    def checked(self, low: float, high: float) -> "Dimension":
        """This dimension with the range [low, high] (must stay inside its hard bounds)."""
        hard_low, hard_high = HARD_BOUNDS[self.name]
        if not (np.isfinite(low) and np.isfinite(high) and low < high):
            raise ConfigError(f"space override {self.name}={low:g},{high:g}: expected LO < HI, "
                              f"both finite", value=(low, high))
        if low < hard_low or high > hard_high or (hard_low == 0 and low <= 0):
            raise ConfigError(f"space override {self.name}={low:g},{high:g}: the range must lie "
                              f"inside ({hard_low:g}, {hard_high:g}] ({self.doc})",
                              value=(low, high), valid=(hard_low, hard_high))
        return replace(self, low=float(low), high=float(high))


DIMENSIONS: tuple[Dimension, ...] = (
    Dimension("k_total", 0.2, 1.0, False,
              "(K_ϑ,i + K_σ,i) / margin_i; ≤ 1 is the no-saturation margin condition"),
    Dimension("k_split", 0.1, 0.9, False, "K_ϑ,i / (K_ϑ,i + K_σ,i)"),
    Dimension("sigma", 2.0, 80.0, True, "σ, 1/rad"),
    Dimension("filter_pole", 5.0, 300.0, True, "A, 1/s, all joints"),
    Dimension("b_over_sigma", 1.2, 40.0, True, "B / σ; > 1 is the condition B > σ"),
    Dimension("xi_fraction", 0.05, 0.95, False, "ξ / min(A/B); < 1 is the condition ξ < A/B"),
    Dimension("gamma_scale", 0.1, 300.0, True, "factor on the margin-sized Γ"),
    Dimension("cap_omega", 40.0, 250.0, True,
              "ω of the inertia cap K_i ≤ M_ii ω² / (B + σ), rad/s"),
)
FRICTION_DIMENSION = Dimension("gamma_friction", 0.1, 300.0, True,
                               "factor on the margin-sized Γ of the friction columns")
HARD_BOUNDS = {"k_total": (0.0, 1.0), "k_split": (0.0, 1.0), "sigma": (0.0, 1e4),
               "filter_pole": (0.0, 1e5), "b_over_sigma": (1.0, 1e4),
               "xi_fraction": (0.0, 1.0), "gamma_scale": (0.0, 1e6),
               "gamma_friction": (0.0, 1e6), "cap_omega": (0.0, 1e4)}
"""Ranges an override may not leave: they are the enforced conditions (open at 0 and at the
condition's bound: k_total ≤ 1, b_over_sigma > 1, xi_fraction < 1)."""
_OPEN_HIGH = {"xi_fraction"}
_OPEN_LOW = {"b_over_sigma"}


@dataclass(frozen=True)
class GainContext:
    """What the space needs to know about the task to turn a point into gains.

    Attributes:
        margin: τ_i^max − sup_t |τ_d,i| per joint, N·m (> 0).
        inertia: M_ii at the trajectory's offset posture, kg·m² per joint.
        gamma_sized: the margin-sized Γ of the model's parameters (`margin_sized_gains`).
        gamma_friction: the margin-sized Γ of the friction columns (empty without friction).
    """

    margin: np.ndarray
    inertia: np.ndarray
    gamma_sized: np.ndarray
    gamma_friction: np.ndarray


@dataclass(frozen=True)
class SearchSpace:
    """The dimensions searched (`DIMENSIONS`, plus `FRICTION_DIMENSION` with friction)."""

    dimensions: tuple[Dimension, ...]

    @classmethod
    def default(cls, friction: bool = False,
                overrides: dict[str, tuple[float, float]] | None = None) -> "SearchSpace":
        """The default space, with `overrides` {name: (low, high)} applied (names checked)."""
        dims = {d.name: d for d in DIMENSIONS + ((FRICTION_DIMENSION,) if friction else ())}
        for name, (low, high) in (overrides or {}).items():
            if name not in dims:
                hint = (" (gamma_friction needs --adapt-friction)"
                        if name == FRICTION_DIMENSION.name else "")
                raise ConfigError(f"space override {name!r}: unknown name{hint}; valid: "
                                  f"{list(dims)}", value=name, valid=list(dims))
            dim = dims[name].checked(low, high)
            if (name in _OPEN_HIGH and high >= HARD_BOUNDS[name][1]) or (
                    name in _OPEN_LOW and low <= HARD_BOUNDS[name][0]):
                raise ConfigError(f"space override {name}={low:g},{high:g}: must stay strictly "
                                  f"inside {HARD_BOUNDS[name]} ({dims[name].doc})",
                                  value=(low, high))
            dims[name] = dim
        return cls(tuple(dims.values()))

    @property
    def names(self) -> list[str]:
        """Names of the dimensions, in order."""
        return [d.name for d in self.dimensions]

    def distributions(self) -> dict:
        """Optuna distributions of the dimensions."""
        import optuna

        return {d.name: optuna.distributions.FloatDistribution(d.low, d.high, log=d.log)
                for d in self.dimensions}

    def gains(self, point: dict[str, float], ctx: GainContext) -> OFTGains:
        """The OFT gains of one point (all conditions of the module docstring hold)."""
        missing = sorted(set(self.names) - set(point))
        if missing:
            raise ConfigError(f"search point lacks {missing}; it needs {self.names}")
        margin = np.asarray(ctx.margin, dtype=float)
        if np.any(margin <= 0):
            raise ConfigError(f"torque margins {margin.round(3).tolist()} N·m must be > 0")
        n = margin.size
        sigma = float(point["sigma"])
        b = float(point["b_over_sigma"]) * sigma
        a = float(point["filter_pole"])
        cap = inertia_cap(ctx.inertia, float(point["cap_omega"]), b, sigma)
        total = float(point["k_total"]) * margin
        k_damping = np.minimum(float(point["k_split"]) * total, cap)
        k_stiffness = np.minimum((1.0 - float(point["k_split"])) * total, cap)
        gamma = float(point["gamma_scale"]) * np.asarray(ctx.gamma_sized, dtype=float)
        if len(ctx.gamma_friction):
            factor = float(point.get("gamma_friction", 1.0))
            gamma = np.concatenate([gamma, factor * np.asarray(ctx.gamma_friction, float)])
        return OFTGains(k_damping=k_damping, k_stiffness=k_stiffness, sigma=sigma,
                        filter_pole=np.full(n, a), filter_gain=np.full(n, b),
                        adaptation_gain=gamma, xi=float(point["xi_fraction"]) * a / b)


def parse_override(text: str) -> tuple[str, tuple[float, float]]:
    """``NAME=LO,HI`` → (name, (lo, hi)); names are checked by `SearchSpace.default`."""
    name, sep, values = text.partition("=")
    parts = values.split(",")
    try:
        if not sep or len(parts) != 2:
            raise ValueError
        low, high = float(parts[0]), float(parts[1])
    except ValueError:
        raise ConfigError(f"space override {text!r}: expected NAME=LO,HI with NAME one of "
                          f"{[d.name for d in DIMENSIONS + (FRICTION_DIMENSION,)]}",
                          value=text) from None
    return name.strip(), (low, high)
