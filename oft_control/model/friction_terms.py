"""The friction terms and their coefficients as two tables (pure Python: the command line
builds its flags from them without numpy). The laws and `JointFriction` are in `friction`.

A term is one `FrictionTerm` entry: its coefficients, its formula, its scalar law and its slope
at rest; a coefficient is one `Coefficient` entry: name, symbol, unit, sign rule, default, TOML
key and flag. Everything else (the checks, the flat layout of the compiled law, the ``[plant]``
keys, the ``oft run`` flags) is made from these tables.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from ..errors import ConfigError

DEFAULT_SMOOTHING = 0.01
"""ε of the smoothed Coulomb term tanh(q̇/ε), rad/s (see the module docstring)."""


# --- the coefficients ------------------------------------------------------------------------

@dataclass(frozen=True)
class Coefficient:
    """One friction coefficient: its name (the `JointFriction` field, the TOML key, the
    ``--friction-coefficient NAME=…`` flag), symbol, unit and sign rule."""

    name: str
    symbol: str
    """ASCII symbol (``f_s``, ``eps``, ``alpha``), accepted by `coefficient_named`."""
    unit: str
    rule: str
    """``"≥ 0"`` (dissipative levels), ``"> 0"`` (scales that divide) or ``"finite"``."""
    description: str
    default: float | None = None
    """Value used when a term needs the coefficient and none is given (None: required)."""
    shared: bool = False
    """One value may serve every joint (else one value per joint is required)."""
    key: str = ""
    """The TOML key of ``[plant]`` and the flag ``--KEY`` (default: the name)."""

    def __post_init__(self) -> None:
        if not self.key:
            object.__setattr__(self, "key", self.name)

    @property
    def flag(self) -> str:
        """The command-line flag (``--stribeck-velocity``)."""
        return "--" + self.key.replace("_", "-")

    def check(self, values: list[float]) -> None:
        """`ConfigError` unless every value is finite and meets `rule`."""
        shown = f"friction {self.name} = {values} {self.unit}"
        if not all(math.isfinite(v) for v in values):
            raise ConfigError(f"{shown} must be finite", value=values)
        if self.rule == "> 0" and any(v <= 0 for v in values):
            raise ConfigError(f"{shown} must be > 0", value=values)
        if self.rule == "≥ 0" and any(v < 0 for v in values):
            raise ConfigError(f"{shown} must be ≥ 0 (friction dissipates energy)", value=values)


COEFFICIENTS: dict[str, Coefficient] = {c.name: c for c in (
    Coefficient("viscous", "f_v", "N·m·s/rad", "≥ 0", "viscous friction f_v"),
    Coefficient("coulomb", "f_c", "N·m", "≥ 0", "Coulomb (sliding) level f_c"),
    Coefficient("static", "f_s", "N·m", "≥ 0", "breakaway level f_s at q̇ → 0⁺"),
    Coefficient("stribeck_velocity", "v_s", "rad/s", "> 0", "Stribeck velocity v_s"),
    Coefficient("smoothing", "eps", "rad/s", "> 0", "smoothing ε of sgn(q̇) ≈ tanh(q̇/ε)",
                default=DEFAULT_SMOOTHING, shared=True, key="coulomb_smoothing"),
    Coefficient("sigmoid_amplitude", "A", "N·m", "≥ 0", "sigmoid amplitude A"),
    Coefficient("sigmoid_slope", "alpha", "s/rad", "> 0", "sigmoid slope α"),
    Coefficient("sigmoid_offset", "s", "rad/s", "finite", "sigmoid offset s (may be < 0)"),
)}
"""Every friction coefficient, in the order of `JointFriction`'s fields."""


# --- the terms: one scalar law each (math only: numba compiles this very source) -------------

def _viscous_law(x, f_v):
    return f_v * x


def _coulomb_law(x, f_c, eps):
    return f_c * math.tanh(x / eps)


def _stribeck_law(x, f_v, f_c, f_s, v_s, eps):
    r = x / v_s
    return f_v * x + (f_c + (f_s - f_c) * math.exp(-(r * r))) * math.tanh(x / eps)


def _sigmoid_law(x, a, alpha, s):
    return 0.5 * a * (math.tanh(0.5 * alpha * (x + s)) - math.tanh(0.5 * alpha * s))


@dataclass(frozen=True)
class FrictionTerm:
    """One friction term: its coefficients (in the order its law takes them), its law, its
    slope at rest and what it already contains."""

    name: str
    coefficients: tuple[str, ...]
    formula: str
    law: Callable
    """τ_f of this term: ``law(q̇, *coefficients)``, N·m, on scalars (compiled by numba in
    `friction`, where both loops call it)."""
    slope: Callable
    """dτ_f/dq̇ at q̇ = 0: ``slope(*coefficients)``, N·m·s/rad."""
    contains: tuple[str, ...] = ()
    """Terms this one already holds (it cannot be combined with them)."""
    neutral: tuple[float, ...] = ()
    """Coefficient values for which the law is exactly 0 (the flat layout of an absent term)."""


FRICTION_TERMS_TABLE: dict[str, FrictionTerm] = {t.name: t for t in (
    FrictionTerm("viscous", ("viscous",), "f_v q̇", _viscous_law,
                 lambda f_v: f_v, neutral=(0.0,)),
    FrictionTerm("coulomb", ("coulomb", "smoothing"), "f_c tanh(q̇/ε)", _coulomb_law,
                 lambda f_c, eps: f_c / eps, neutral=(0.0, 1.0)),
    FrictionTerm("stribeck", ("viscous", "coulomb", "static", "stribeck_velocity", "smoothing"),
                 "(f_c + (f_s − f_c) exp(−(q̇/v_s)²)) tanh(q̇/ε) + f_v q̇", _stribeck_law,
                 lambda f_v, f_c, f_s, v_s, eps: f_v + f_s / eps,
                 contains=("viscous", "coulomb"), neutral=(0.0, 0.0, 0.0, 1.0, 1.0)),
    FrictionTerm("sigmoid", ("sigmoid_amplitude", "sigmoid_slope", "sigmoid_offset"),
                 "A/(1 + exp(−α(q̇ + s))) − A/(1 + exp(−α s))", _sigmoid_law,
                 lambda a, alpha, s: 0.25 * a * alpha * (1 - math.tanh(0.5 * alpha * s) ** 2),
                 neutral=(0.0, 1.0, 0.0)),
)}
"""Every friction term, in canonical order (the order of a model string and of the law's sum)."""

FRICTION_TERMS = tuple(FRICTION_TERMS_TABLE)
"""Names of the friction terms a ``model`` string combines with ``+``."""

FLAT_FIELDS = tuple(f"{t.name}.on" if k < 0 else f"{t.name}.{t.coefficients[k]}"
                    for t in FRICTION_TERMS_TABLE.values()
                    for k in range(-1, len(t.coefficients)))
"""Layout of the flat parameter vector of `friction_torque_flat` (length len(FLAT_FIELDS)·n).

Field-major blocks of n values each (block k holds joints 0 … n−1 at params[k n : (k + 1) n]):
per term of `FRICTION_TERMS_TABLE`, in order, a block ``TERM.on`` (1 where the model has the
term, else 0) and then one block per coefficient of the term, in the order its law takes them
(an absent term holds its `FrictionTerm.neutral` values).
"""


def parse_model(model: str) -> tuple[str, ...]:
    """The terms of a model string such as ``"viscous+coulomb"``, in `FRICTION_TERMS` order."""
    if not isinstance(model, str) or not model.strip():
        raise ConfigError(f"friction model {model!r} must be a non-empty string of terms "
                          f"{list(FRICTION_TERMS)} joined by '+', e.g. 'viscous+coulomb'")
    terms = [t.strip().lower() for t in model.split("+")]
    unknown = [t for t in terms if t not in FRICTION_TERMS]
    if unknown:
        raise ConfigError(f"friction model {model!r}: unknown term(s) {unknown}; valid terms are "
                          f"{list(FRICTION_TERMS)} joined by '+', e.g. 'viscous+coulomb'",
                          value=unknown[0], valid=list(FRICTION_TERMS))
    if len(set(terms)) != len(terms):
        raise ConfigError(f"friction model {model!r} names a term twice")
    for t in terms:
        clash = sorted(set(FRICTION_TERMS_TABLE[t].contains) & set(terms))
        if clash:
            raise ConfigError(f"friction model {model!r}: {t!r} already contains the "
                              f"{' and '.join(clash)} term{'s' if len(clash) > 1 else ''}; use "
                              f"{t!r} without {clash}")
    return tuple(t for t in FRICTION_TERMS if t in terms)


def coefficient_named(key: str) -> str:
    """The coefficient name of `key`: a name (``static``), a symbol (``f_s``) or either behind a
    term (``stribeck.f_s``, which must be a coefficient of that term)."""
    term, _, key_only = key.rpartition(".")
    by_symbol = {c.symbol: c.name for c in COEFFICIENTS.values()}
    name = key_only if key_only in COEFFICIENTS else by_symbol.get(key_only)
    valid = [f"{c.name} ({c.symbol}, {c.unit})" for c in COEFFICIENTS.values()]
    if name is None:
        raise ConfigError(f"friction coefficient {key!r} is unknown; valid: {valid}",
                          value=key, valid=list(COEFFICIENTS))
    if term:
        if term not in FRICTION_TERMS_TABLE:
            raise ConfigError(f"friction coefficient {key!r}: unknown term {term!r}; valid "
                              f"terms: {list(FRICTION_TERMS)}", value=term,
                              valid=list(FRICTION_TERMS))
        if name not in FRICTION_TERMS_TABLE[term].coefficients:
            raise ConfigError(f"friction coefficient {key!r}: the {term} term takes "
                              f"{list(FRICTION_TERMS_TABLE[term].coefficients)}", value=key)
    return name
