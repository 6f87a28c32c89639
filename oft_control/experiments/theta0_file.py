"""θ̂(0) files: the controller's initial estimate read from JSON (``oft identify`` writes them):
the regressor's parameters by name, then optionally the friction columns' entries."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..model.robot import Robot
from ..regressor.base import Regressor
from ..toml_input import is_finite_number


@dataclass(frozen=True)
class Theta0File:
    """A θ̂(0) file read for a controller's regressor (`load_theta0_file`)."""

    model: np.ndarray
    """θ̂(0) of the regressor's own parameters, in its order."""
    friction: dict[str, float]
    """θ̂_f(0) of friction columns: ``<joint>.<column>`` → f_v (N·m·s/rad), f_c (N·m) or J_m
    (kg·m²); `friction_setup` starts the ``--adapt-friction`` columns from them."""
    coulomb_smoothing: float | None = None
    """ε (rad/s) of the Coulomb entries' tanh(q̇/ε), when the file says."""


def load_theta0_file(path: str, regressor: Regressor, robot: Robot) -> Theta0File:
    """θ̂(0) from a JSON file ``{"parameter_names": [...], "theta": [...]}`` whose names begin
    with the regressor's, in order, optionally followed by friction-column entries
    ``<joint>.viscous``, ``<joint>.coulomb``, ``<joint>.rotor_inertia`` (``oft identify``
    writes such files; ``coulomb_smoothing`` may give ε of the Coulomb entries)."""
    import json

    from ..regressor.friction import FRICTION_COLUMNS, entry_name

    where = str(path)
    try:
        doc = json.loads(Path(path).read_text())
    except OSError as exc:
        raise ConfigError(f"cannot read the θ̂(0) file: {exc.strerror}", where=where) from None
    except json.JSONDecodeError as exc:
        raise ConfigError(f"not a JSON θ̂(0) file: {exc}", where=where) from None
    if not isinstance(doc, dict) or not {"parameter_names", "theta"} <= set(doc):
        raise ConfigError("a θ̂(0) file needs the keys 'parameter_names' and 'theta'",
                          where=where, valid=["parameter_names", "theta"])
    if not isinstance(doc["parameter_names"], list) or not isinstance(doc["theta"], list):
        raise ConfigError("parameter_names and theta of a θ̂(0) file are lists", where=where)
    names, expected = [str(n) for n in doc["parameter_names"]], list(regressor.parameter_names)
    if names[:len(expected)] != expected:
        first = next((k for k, (a, b) in enumerate(zip(names, expected)) if a != b),
                     min(len(names), len(expected)))
        raise ConfigError(f"the file has {len(names)} parameters, the controller's regressor of "
                          f"{robot.name} has {len(expected)}; first difference at entry {first}: "
                          f"{names[first] if first < len(names) else 'none'!r} vs "
                          f"{expected[first] if first < len(expected) else 'none'!r} (a file "
                          f"for another robot or model?)", where=where,
                          value=len(names), valid=len(expected))
    values = doc["theta"]
    if len(values) != len(names):
        raise ConfigError(f"theta has {len(values)} values and parameter_names {len(names)} "
                          f"names; one number per name", where=where,
                          value=len(values), valid=len(names))
    for k, value in enumerate(values):
        if not is_finite_number(value):
            raise ConfigError(f"theta[{k}] ({names[k]}) = {value!r} is not a finite number",
                              where=where, value=value)
    theta = np.array([float(v) for v in values])
    valid = [entry_name(j, c) for c in FRICTION_COLUMNS for j in robot.joint_names]
    extra: dict[str, float] = {}
    for name, value in zip(names[len(expected):], theta[len(expected):].tolist()):
        if name not in valid:
            raise ConfigError(f"entry {name!r} after the regressor's {len(expected)} parameters "
                              f"is not a friction column of {robot.name}; valid: "
                              f"<joint>.<column> with a joint of {robot.joint_names} and a "
                              f"column of {list(FRICTION_COLUMNS)}", where=where, value=name)
        if name in extra:
            raise ConfigError(f"entry {name!r} is named twice", where=where, value=name)
        if value < 0:
            raise ConfigError(f"{name} = {value:g} must be ≥ 0 (a friction coefficient or "
                              f"rotor inertia)", where=where, value=value)
        extra[name] = value
    eps = doc.get("coulomb_smoothing")
    if eps is not None and not (is_finite_number(eps) and float(eps) > 0):
        raise ConfigError(f"coulomb_smoothing = {eps!r} must be a number > 0 (rad/s)",
                          where=where, value=eps)
    return Theta0File(theta[:len(expected)], extra, None if eps is None else float(eps))


def columns_of(file: Theta0File) -> str:
    """The ``--adapt-friction`` terms of a θ̂(0) file's friction entries."""
    from ..regressor.friction import columns_named

    return "+".join(columns_named(file.friction))
