"""One base class for every controller's gains (`GainSet`) and the OFT law's gains (`OFTGains`).

Each gain set is a frozen dataclass whose fields carry a ``size`` tag in their metadata:
``"joint"`` (one value per joint), ``"parameter"`` (one per regressor parameter) or
``"scalar"``, and a ``doc`` (symbol and unit). Validation (finite, > 0, broadcast from one
value), scaling, the dict round trip and the names the CLI and the TOML files accept all come
from those fields. This module imports numpy only when gains are used, so the command line
can list the names cheaply.
"""

from __future__ import annotations

from dataclasses import Field, dataclass, field, fields, replace
from typing import TYPE_CHECKING, Any, ClassVar

from ..errors import ConfigError

if TYPE_CHECKING:                 # numpy only when gains are used (module docstring)
    import numpy as np


def joint_gain(doc: str):
    """A field with one value per joint."""
    return field(metadata={"size": "joint", "doc": doc})


def parameter_gain(doc: str):
    """A field with one value per regressor parameter."""
    return field(metadata={"size": "parameter", "doc": doc})


def scalar_gain(doc: str):
    """A field with one value."""
    return field(metadata={"size": "scalar", "doc": doc})


def positive_vector(name: str, value, size: int | None):
    """`value` as a float vector of `size` entries (one value broadcasts), each finite and > 0."""
    import numpy as np

    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if size is not None and arr.shape == (1,):
        arr = np.full(size, arr[0])
    if arr.ndim != 1 or (size is not None and arr.shape != (size,)):
        raise ConfigError(f"gain {name} = {np.asarray(value).tolist()} needs {size} values")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ConfigError(f"gain {name} = {arr.tolist()} must be finite and > 0")
    return arr


class GainSet:
    """Base of the gain dataclasses: validation, scaling, dict round trip, field sizes."""

    __dataclass_fields__: ClassVar[dict[str, Field[Any]]]   # every subclass is a dataclass

    @classmethod
    def from_oft(cls, oft: OFTGains) -> GainSet:
        """This controller's gains derived from the OFT gains of an arm (each subclass)."""
        raise NotImplementedError(f"{cls.__name__} does not derive its gains from the OFT gains")

    @classmethod
    def field_sizes(cls) -> dict[str, str]:
        """{gain name: "joint" | "parameter" | "scalar"}, in field order."""
        return {f.name: f.metadata["size"] for f in fields(cls)}

    def validated(self, num_joints: int, num_parameters: int | None):
        """A copy with every gain checked (finite, > 0) and broadcast to its size; with
        `num_parameters` None the per-parameter gains are kept as they are."""
        values = {}
        for f in fields(self):
            kind = f.metadata["size"]
            if kind == "parameter" and num_parameters is None:
                values[f.name] = getattr(self, f.name)
                continue
            size = {"joint": num_joints, "parameter": num_parameters, "scalar": 1}[kind]
            arr = positive_vector(f.name, getattr(self, f.name), size)
            values[f.name] = float(arr[0]) if kind == "scalar" else arr
        return type(self)(**values)

    def scaled(self, **factors: float):
        """A copy with some gains multiplied, e.g. ``scaled(adaptation_gain=10)``."""
        import numpy as np

        names = list(self.field_sizes())
        unknown = set(factors) - set(names)
        if unknown:
            raise ConfigError(f"unknown gain(s) {sorted(unknown)}; valid: {names}")
        return replace(self, **{k: np.asarray(getattr(self, k)) * v for k, v in factors.items()})

    def with_values(self, **values):
        """A copy with some gains replaced (a scalar gain takes one number; checked when the
        controller validates its gains)."""
        import numpy as np

        sizes = self.field_sizes()
        unknown = set(values) - set(sizes)
        if unknown:
            raise ConfigError(f"unknown gain(s) {sorted(unknown)}; valid: {list(sizes)}")
        out = {}
        for k, v in values.items():
            arr = np.asarray(v, dtype=float).ravel()
            if sizes[k] == "scalar":
                if arr.size != 1:
                    raise ConfigError(f"gain {k} = {arr.tolist()} takes one value")
                out[k] = float(arr[0])
            else:
                out[k] = arr
        return replace(self, **out)

    def to_dict(self) -> dict:
        """JSON-ready gains."""
        import numpy as np

        return {f.name: np.asarray(getattr(self, f.name)).tolist()
                for f in fields(self)}

    @classmethod
    def from_dict(cls, d: dict):
        """Inverse of `to_dict`; unknown or missing keys are rejected."""
        names = set(cls.field_sizes())
        unknown, missing = set(d) - names, names - set(d)
        if unknown or missing:
            raise ConfigError(f"gains: unknown keys {sorted(unknown)}, missing {sorted(missing)}; "
                              f"valid keys: {sorted(names)}")
        return cls(**d)


@dataclass(frozen=True)
class OFTGains(GainSet):
    """Gains of τ = Y_d θ̂ + K_ϑ tanh(ϑ) + K_σ tanh(σ q̃) with ϑ̇ = B dq̃/dt − A tanh(ϑ)
    (docs/theory.md §3).

    Attributes:
        k_damping: K_ϑ, N·m, per joint: amplitude of the saturated damping (filter) term.
        k_stiffness: K_σ, N·m, per joint: amplitude of the saturated proportional term.
        sigma: σ, 1/rad: slope of tanh(σ q̃) (stiffness near zero is σ·K_σ, N·m/rad).
        filter_pole: A, 1/s, per joint: decay rate of the velocity filter.
        filter_gain: B, per joint: input gain of the velocity filter.
        adaptation_gain: Γ, per parameter (diagonal), > 0.
        xi: ξ, weight of the tanh(ϑ) − tanh(σ q̃) term in the update law (0 < ξ).
    """

    @classmethod
    def from_oft(cls, oft: "OFTGains") -> "OFTGains":
        """The OFT gains of an arm are themselves (the baselines derive theirs from them)."""
        return oft

    # validated: an array per joint or parameter, a float per scalar ((B, ·) arrays, and
    # (B, 1) for the scalars, in a controller stacked for a batch)
    k_damping: np.ndarray = joint_gain("K_ϑ, N·m")
    k_stiffness: np.ndarray = joint_gain("K_σ, N·m")
    sigma: float | np.ndarray = scalar_gain("σ, 1/rad")
    filter_pole: np.ndarray = joint_gain("A, 1/s")
    filter_gain: np.ndarray = joint_gain("B")
    adaptation_gain: np.ndarray = parameter_gain("Γ")
    xi: float | np.ndarray = scalar_gain("ξ")

    def broken_conditions(self) -> list[str]:
        """The condition of docs/theory.md §4 on the update gain that these gains break,
        ξ < min A_i/B_i, with its bound and what to change (B > σ is not checked: the paper's
        ``seed`` preset has B = σ)."""
        import numpy as np

        a = np.atleast_1d(np.asarray(self.filter_pole, float))
        b = np.atleast_1d(np.asarray(self.filter_gain, float))
        xi = float(np.asarray(self.xi, float).ravel()[0])
        out = []
        bound = float(np.min(a / b)) if a.size and b.size else float("inf")
        if xi >= bound:
            out.append(f"xi = {xi:.4g} is not below min A/B = {bound:.4g} (the update law's "
                       f"condition ξ < A/B, docs/theory.md §4): lower xi below {bound:.4g} or "
                       f"raise filter_pole/filter_gain")
        return out
