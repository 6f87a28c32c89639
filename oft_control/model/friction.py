"""Joint friction of a plant: τ_f(q̇), per joint, in the forms used to model real arms.

The plant with friction is M(q) q̈ + C(q, q̇) q̇ + g(q) + τ_f(q̇) = sat(τ) (docs/theory.md §7).
A `JointFriction` is a sum of the terms named in its ``model`` (joined by ``+``). Every term is
one entry of `FRICTION_TERMS_TABLE` and every coefficient one entry of `COEFFICIENTS`; the
checks, the flat layout of the compiled law, the TOML keys and the command-line flags are all
made from these two tables:

* ``viscous``:  f_v q̇
* ``coulomb``:  f_c tanh(q̇/ε)                       (smoothed sgn(q̇))
* ``stribeck``: (f_c + (f_s − f_c) exp(−(q̇/v_s)²)) tanh(q̇/ε) + f_v q̇
                (the whole Stribeck law: it already holds a viscous and a Coulomb term, so it
                cannot be combined with ``viscous`` or ``coulomb``)
* ``sigmoid``:  A/(1 + exp(−α(q̇ + s))) − A/(1 + exp(−α s))
                (the form identified on the Franka Emika Panda, Gaz et al., RA-L 2019; zero at
                q̇ = 0; evaluated as A/2·[tanh(α(q̇ + s)/2) − tanh(α s/2)], which is the same
                number without overflow of exp)

e.g. ``model = "viscous+coulomb"`` in a TOML file or ``--friction-model viscous+coulomb`` on a
command line. Units: q̇ in rad/s, f_v in N·m·s/rad, f_c, f_s, A in N·m, ε, v_s, s in rad/s,
α in s/rad, τ_f in N·m.

Why ε ≳ 0.01 rad/s: near q̇ = 0 the smoothed Coulomb term is a viscous damper of slope
f_c/ε. On the two-link arm with the CICESE values (f_c = (7.17, 1.734) N·m) the velocity
dynamics M q̈ = −diag(f_v + f_c/ε) q̇ have their fastest mode at λ ≈ 4.6/ε 1/s (λ = 462 1/s
at ε = 0.01 rad/s, at q₂ = 0 where M is closest to singular; 152 1/s at q₂ = π/2; see
`coulomb_mode_rate`). Classical RK4 is stable on a real mode only while λh ≤ 2.785, so at
h = 1 ms ε must exceed ≈ 1.7e-3 rad/s, and for the step to resolve the mode (λh ≲ 0.5, where
RK4's local error ∝ (λh)⁵ is small) ε ≳ 0.01 rad/s. A smaller ε needs a proportionally smaller
step; the exact sgn is not Lipschitz at all (stick–slip would need an event-driven integrator).

Each term's arithmetic is written once, as a scalar law in `friction_terms` that numba
compiles: the compiled loop calls it through `friction_law.friction_torque_flat` (on the
flat vector of `JointFriction.to_flat`), and so does `JointFriction.torque`, the numpy path —
no twin. Adding a term is one `FrictionTerm` entry with its law and one line in
`friction_torque_flat`; `tests/model/test_friction.py` fails when the line is missing. This
module imports no numba: the compiled law is loaded on the first `torque` call.
"""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from .friction_terms import (  # noqa: F401
    COEFFICIENTS,
    DEFAULT_SMOOTHING,
    FLAT_FIELDS,
    FRICTION_TERMS,
    FRICTION_TERMS_TABLE,
    Coefficient,
    FrictionTerm,
    coefficient_named,
    parse_model,
)


@dataclass(frozen=True, eq=False)
class JointFriction:
    """Per-joint friction τ_f(q̇) of a plant (module docstring for the laws).

    Attributes:
        model: terms joined by ``+`` (``viscous``, ``coulomb``, ``stribeck``, ``sigmoid``);
            stored in canonical order (e.g. ``"coulomb+viscous"`` → ``"viscous+coulomb"``).
        viscous: f_v, N·m·s/rad, (n,), ≥ 0 (``viscous`` and ``stribeck``).
        coulomb: f_c, N·m, (n,), ≥ 0 (``coulomb`` and ``stribeck``).
        static: f_s, N·m, (n,), ≥ 0, the breakaway level at q̇ → 0⁺ (``stribeck``).
        stribeck_velocity: v_s, rad/s, (n,), > 0 (``stribeck``).
        smoothing: ε, rad/s, > 0, one value or (n,) (``coulomb`` and ``stribeck``; default
            0.01 rad/s).
        sigmoid_amplitude: A, N·m, (n,), ≥ 0 (``sigmoid``).
        sigmoid_slope: α, s/rad, (n,), > 0 (``sigmoid``).
        sigmoid_offset: s, rad/s, (n,), any finite value (``sigmoid``; Panda has s < 0 on
            some joints).
    The fields are the entries of `COEFFICIENTS`; their rules come from there. A coefficient
    the model does not use must be left out (None): it is rejected, not ignored.
    """

    model: str
    viscous: np.ndarray | None = None
    coulomb: np.ndarray | None = None
    static: np.ndarray | None = None
    stribeck_velocity: np.ndarray | None = None
    smoothing: np.ndarray | float | None = None
    sigmoid_amplitude: np.ndarray | None = None
    sigmoid_slope: np.ndarray | None = None
    sigmoid_offset: np.ndarray | None = None

    def __post_init__(self) -> None:
        terms = parse_model(self.model)
        object.__setattr__(self, "model", "+".join(terms))
        needed = [c for c in COEFFICIENTS
                  if any(c in FRICTION_TERMS_TABLE[t].coefficients for t in terms)]
        given = {c for c in COEFFICIENTS if getattr(self, c) is not None}
        extra = sorted(given - set(needed))
        if extra:
            raise ConfigError(f"friction model {self.model!r} does not use {extra}; it takes "
                              f"{needed}", value=extra[0], valid=needed)
        for c in needed:
            if getattr(self, c) is None and COEFFICIENTS[c].default is not None:
                object.__setattr__(self, c, COEFFICIENTS[c].default)
        missing = [c for c in needed if getattr(self, c) is None]
        if missing:
            raise ConfigError(f"friction model {self.model!r} needs {missing} "
                              f"(one value per joint)")
        arrays = {c: np.atleast_1d(np.asarray(getattr(self, c), dtype=float)).copy()
                  for c in needed}
        vectors = [c for c in needed if not COEFFICIENTS[c].shared]
        first = vectors[0] if vectors else needed[0]
        n = arrays[first].shape[0] if arrays[first].ndim == 1 else -1
        for c in needed:
            arr = arrays[c]
            if COEFFICIENTS[c].shared and arr.shape == (1,) and n > 0:
                arr = np.full(n, arr[0])
            if arr.ndim != 1 or n <= 0 or arr.shape != (n,):
                raise ConfigError(f"friction {c} = {np.asarray(getattr(self, c)).tolist()} "
                                  f"{COEFFICIENTS[c].unit} needs one value per joint; the other "
                                  f"coefficients have {max(n, 0)} "
                                  f"({first} = {np.asarray(getattr(self, first)).tolist()})")
            COEFFICIENTS[c].check(arr.tolist())
            arr.setflags(write=False)
            object.__setattr__(self, c, arr)

    # --- sizes and terms -----------------------------------------------------------------
    @property
    def terms(self) -> tuple[str, ...]:
        """The terms of `model`, in `FRICTION_TERMS` order."""
        return tuple(self.model.split("+"))

    @property
    def num_joints(self) -> int:
        """Number of joints n."""
        return next(getattr(self, c) for c in COEFFICIENTS
                    if getattr(self, c) is not None).shape[0]

    def _values(self, term: FrictionTerm) -> list[np.ndarray]:
        return [getattr(self, c) for c in term.coefficients]

    # --- the law -------------------------------------------------------------------------
    def torque(self, v) -> np.ndarray:
        """τ_f(q̇), N·m, for joint velocities v (rad/s) of shape (…, n)."""
        v = np.asarray(v, dtype=float)
        n = self.num_joints
        if v.ndim == 0 or v.shape[-1] != n:
            raise ConfigError(f"friction torque: velocity of shape {v.shape} needs a last axis "
                              f"of {n} joints")
        rows = np.ascontiguousarray(v.reshape(-1, n))
        out = np.empty_like(rows)
        from .friction_law import friction_rows
        friction_rows(self._flat, rows, out)
        return out.reshape(v.shape)

    def damping_slope(self) -> np.ndarray:
        """dτ_f,i/dq̇_i at q̇ = 0, N·m·s/rad (n,): the stiffness the integrator must resolve."""
        slope = np.zeros(self.num_joints)
        for name in self.terms:
            term = FRICTION_TERMS_TABLE[name]
            for j, values in enumerate(zip(*self._values(term))):
                slope[j] += term.slope(*(float(x) for x in values))
        return slope

    # --- flat layout and serialisation ---------------------------------------------------
    def to_flat(self) -> np.ndarray:
        """The flat parameter vector (len(FLAT_FIELDS)·n,) of `friction_law.friction_torque_flat` (a copy)."""
        return self._flat.copy()

    @cached_property
    def _flat(self) -> np.ndarray:
        """The vector of `to_flat`, built once (read-only): the numpy loop's `torque` reads
        it at every RK4 stage."""
        flat = self._flat_vector()
        flat.setflags(write=False)
        return flat

    def _flat_vector(self) -> np.ndarray:
        n = self.num_joints
        blocks = []
        for term in FRICTION_TERMS_TABLE.values():
            on = term.name in self.terms
            blocks.append(np.full(n, 1.0 if on else 0.0))
            values = self._values(term) if on else [np.full(n, x) for x in term.neutral]
            blocks += [np.asarray(b, float) for b in values]
        return np.concatenate(blocks)

    def to_dict(self) -> dict:
        """JSON/TOML-ready description: ``model`` and the coefficients it uses (lists)."""
        out: dict = {"model": self.model}
        for c in COEFFICIENTS:
            value = getattr(self, c)
            if value is not None:
                out[c] = np.asarray(value).tolist()
        return out

    @classmethod
    def from_dict(cls, d: dict) -> JointFriction:
        """Inverse of `to_dict`; unknown keys are rejected."""
        if not isinstance(d, dict) or "model" not in d:
            raise ConfigError(f"friction: {d!r} needs a 'model' key (terms "
                              f"{list(FRICTION_TERMS)} joined by '+')")
        unknown = sorted(set(d) - {"model", *COEFFICIENTS})
        if unknown:
            raise ConfigError(f"friction: unknown key(s) {unknown}; valid keys: "
                              f"{['model', *COEFFICIENTS]}", value=unknown[0],
                              valid=["model", *COEFFICIENTS])
        return cls(**d)

    def __eq__(self, other) -> bool:
        if not isinstance(other, JointFriction):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]


# --- presets -----------------------------------------------------------------------------------

CICESE_TWO_LINK_FRICTION = JointFriction("viscous+coulomb", viscous=np.array([2.288, 0.175]),
                                         coulomb=np.array([7.17, 1.734]),
                                         smoothing=DEFAULT_SMOOTHING)
"""Viscous + Coulomb friction of the CICESE two-link direct-drive arm (Reyes & Kelly,
Mechatronics 11, 2001): f_v = (2.288, 0.175) N·m·s/rad, f_c = (7.17, 1.734) N·m, ε = 0.01 rad/s."""

PANDA_SIGMOID_FRICTION = JointFriction(
    "sigmoid",
    sigmoid_amplitude=np.array([0.54615, 0.87224, 0.64068, 1.2794, 0.83904, 0.30301, 0.56489]),
    sigmoid_slope=np.array([5.1181, 9.0657, 10.136, 5.5903, 8.3469, 17.133, 10.336]),
    sigmoid_offset=np.array([0.039533, 0.025882, -0.04607, 0.036194, 0.026226, -0.021047,
                             0.0035526]))
"""Sigmoid friction of the Franka Emika Panda's 7 joints identified by Gaz, Cognetti, Oliva,
Robuffo Giordano and De Luca (IEEE RA-L 4(4), 2019): A (N·m), α (s/rad), s (rad/s)."""

FRICTION_PRESETS: dict[str, JointFriction] = {
    "cicese_two_link": CICESE_TWO_LINK_FRICTION,
    "panda_sigmoid": PANDA_SIGMOID_FRICTION,
}
"""Named friction models (``friction = "cicese_two_link"`` in a file)."""


def friction_preset(name: str) -> JointFriction:
    """A named friction model of `FRICTION_PRESETS`."""
    try:
        return FRICTION_PRESETS[name]
    except KeyError:
        raise ConfigError(f"unknown friction preset {name!r}; valid: "
                          f"{sorted(FRICTION_PRESETS)}") from None


def from_urdf_dynamics(urdf_path, joint_names, smoothing: float = DEFAULT_SMOOTHING
                       ) -> JointFriction:
    """Viscous + Coulomb friction from a URDF's ``<dynamics damping="…" friction="…"/>``.

    ``damping`` (N·m·s/rad) becomes f_v and ``friction`` (N·m) becomes f_c (smoothed with ε);
    a joint without a ``<dynamics>`` element, or without one of the attributes, gets 0 (the
    URDF default).

    Args:
        urdf_path: the URDF file.
        joint_names: the moving joints in q order (e.g. `Robot.joint_names`).
        smoothing: ε of the Coulomb term, rad/s.
    """
    path = Path(urdf_path)
    try:
        root = ElementTree.parse(path).getroot()
    except (OSError, ElementTree.ParseError) as exc:
        raise ConfigError(f"cannot read joint dynamics from {path}: {exc}") from None
    joints = {j.get("name"): j for j in root.iter("joint")}
    names = list(joint_names)
    unknown = [j for j in names if j not in joints]
    if unknown:
        raise ConfigError(f"{path}: no joint(s) {unknown}; the file has "
                          f"{sorted(k for k in joints if k)}")
    values = np.zeros((2, len(names)))
    for i, name in enumerate(names):
        dyn = joints[name].find("dynamics")
        for k, attr in enumerate(("damping", "friction")):
            text = dyn.get(attr) if dyn is not None else None
            if text is None:
                continue
            try:
                values[k, i] = float(text)
            except ValueError:
                raise ConfigError(f"{path}: joint {name!r} has <dynamics {attr}={text!r}>, "
                                  f"not a number") from None
    return JointFriction("viscous+coulomb", viscous=values[0], coulomb=values[1],
                         smoothing=smoothing)


def coulomb_mode_rate(friction: JointFriction, inverse_inertia: np.ndarray) -> float:
    """Fastest rate λ (1/s) of q̈ = −M⁻¹ diag(dτ_f/dq̇ at 0) q̇: RK4 at step h needs λh ≤ 2.785.

    Args:
        friction: the plant's friction.
        inverse_inertia: M(q)⁻¹ at the posture of interest, 1/(kg·m²), (n, n).
    """
    m_inv = np.asarray(inverse_inertia, dtype=float)
    return float(np.max(np.real(np.linalg.eigvals(m_inv @ np.diag(friction.damping_slope())))))
