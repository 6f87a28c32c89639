"""Gain presets as TOML files: the bundled ones (``oft_control/presets/*.toml``), the files
`oft tune` writes, and any a user keeps (``oft run --preset-file FILE``).

A preset file has three tables::

    [preset]      name, controller (registered name), description, command (how it was made)
    [tuned_for]   robot, trajectory, torque_limit, theta0_scale, sensor, plant, monte_carlo, …
    [gains]       the controller's gains by name (numbers or one value per joint/parameter)

``[tuned_for]`` records what the gains were made for; `mismatches` names what differs from a
run, so ``oft run`` can warn when a preset is used on something else — on another plant too
(``[tuned_for.plant]``: engine, friction, armature, actuator lag, plant URDF; `plant_record`). This module imports no
numpy (the command line lists the bundled names with it).

The θ̂(0) convention: ``theta0_scale = x`` records that the gains were judged from the initial
estimate θ̂(0) = x·θ (`oft tune` judges from x = 0, no prior knowledge, by default). A preset
holds for every start at least as close to θ, |1 − x'| ≤ |1 − x|: only a run that starts
farther from θ is a mismatch (a preset tuned from 0 is used without a warning at ``oft run``'s
default 0.8).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import ConfigError
from ..toml_input import (
    is_finite_number,
    is_number,
    read_toml,  # noqa: F401  (the one TOML reader; re-exported)
)

BUNDLED_DIR = Path(__file__).resolve().parent.parent / "presets"
"""Folder of the bundled preset files."""


@dataclass(frozen=True)
class PresetFile:
    """One preset: gains by name and what they were tuned for.

    Attributes:
        name: the preset's name.
        controller: the registered controller the gains belong to (``adaptive_oft`` …).
        gains: {gain name: number or list of numbers}.
        tuned_for: what the gains were made for (robot, trajectory, torque_limit, sensor, …).
        description: one line for people.
        command: the command that produced the preset, if recorded.
        path: the file it was read from (None for one built in memory).
        extra: what `oft tune` records in ``[preset]`` about its study: ``written_by``,
            ``trials`` (complete trials when written), ``settled`` (false: no candidate
            settled on every member; written only with ``--write-unsettled``).
    """

    name: str
    controller: str
    gains: dict
    tuned_for: dict = field(default_factory=dict)
    description: str = ""
    command: str = ""
    path: Path | None = None
    extra: dict = field(default_factory=dict)

    def mismatches(self, actual: dict) -> list[str]:
        """'key: tuned for X, used with Y' for each `tuned_for` key whose value differs from
        `actual` (keys missing from `actual` are not compared; ``theta0_scale`` differs only
        when `actual` starts farther from θ, see the module docstring)."""
        out = []
        for key, want in self.tuned_for.items():
            if key == "theta0_scale" and key in actual and _is(want, "number") \
                    and _is(actual[key], "number"):
                if abs(1.0 - actual[key]) > abs(1.0 - want) + 1e-12:
                    out.append(f"{key}: tuned from θ̂(0) = {want!r}·θ, used from "
                               f"{actual[key]!r}·θ (farther from θ)")
                continue
            if key in actual and not _same(want, actual[key]):
                out.append(f"{key}: tuned for {want!r}, used with {actual[key]!r}")
        return out

    def to_toml(self) -> str:
        """The file text (`load_preset_file` reads it back)."""
        lines = ["[preset]", f"name = {_toml(self.name)}", f"controller = {_toml(self.controller)}",
                 f"description = {_toml(self.description)}"]
        if self.command:
            lines.append(f"command = {_toml(self.command)}")
        lines += [f"{k} = {_toml(self.extra[k])}" for k in EXTRA_KEYS if k in self.extra]
        lines += ["", "[tuned_for]"] + [f"{k} = {_toml(v)}" for k, v in self.tuned_for.items()]
        lines += ["", "[gains]"] + [f"{k} = {_toml(v)}" for k, v in self.gains.items()]
        return "\n".join(lines) + "\n"


def plant_record(plant: dict) -> dict:
    """A plant description (`PlantSpec.to_dict`) as ``[tuned_for] plant`` records it and
    `mismatches` compares it: None and empty values left out, tuples as lists, numbers as
    floats, a one-value list as its value (so a run's ``--viscous 0.05`` equals a file's
``viscous = 0.05``)."""
    def plain(value):
        if isinstance(value, dict):
            return {k: plain(v) for k, v in value.items() if v is not None and v != {}}
        if isinstance(value, (list, tuple)):     # one value stands for every joint
            return plain(value[0]) if len(value) == 1 else [plain(v) for v in value]
        if is_number(value):
            return float(value)
        return value
    return plain(plant)


def _same(a, b) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return set(a) == set(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)
    return a == b


def _toml_string(text: str) -> str:
    """A TOML basic string of `text`: backslash, quote and every control character escaped
    (a robot file ``we\\x1bird.urdf`` stays readable); a lone surrogate (a file name that is
    not UTF-8) is written as the text ``\\udcXX``."""
    text = text.encode("utf-8", "backslashreplace").decode("utf-8")
    out = []
    for c in text:
        if c in '"\\':
            out.append("\\" + c)
        elif ord(c) < 0x20 or ord(c) == 0x7F:
            out.append(f"\\u{ord(c):04x}")
        else:
            out.append(c)
    return '"' + "".join(out) + '"'


def _toml(value) -> str:
    """A TOML value: strings, numbers (full precision), booleans, lists and inline tables."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, (int, float)):
        if not math.isfinite(value):
            raise ConfigError(f"a preset value must be finite, got {value!r}")
        return repr(float(value)) if isinstance(value, float) else str(value)
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + " }"
    if hasattr(value, "tolist"):
        return _toml(value.tolist())
    return "[" + ", ".join(_toml(v) for v in value) + "]"


def load_preset_file(path: str | Path) -> PresetFile:
    """Read and check a preset file; a bad one raises `ConfigError` naming the file and key."""
    path = Path(path)
    return preset_from_document(read_toml(path, "preset file"), path)


def preset_from_document(data: dict, path: Path) -> PresetFile:
    """The checked `PresetFile` of a parsed preset document read from `path`."""
    unknown = sorted(set(data) - {"preset", "tuned_for", "gains"})
    if unknown or not isinstance(data.get("preset"), dict) or not isinstance(data.get("gains"),
                                                                              dict):
        raise ConfigError("expected the tables [preset], [tuned_for] and [gains]"
                          + (f"; unknown key {unknown[0]!r}" if unknown else ""), where=str(path))
    head = data["preset"]
    bad = sorted(set(head) - set(HEAD_KEYS))
    if bad:
        raise ConfigError(f"preset.{bad[0]}: unknown key; valid: {', '.join(sorted(HEAD_KEYS))}",
                          where=str(path))
    for key, kind in HEAD_KEYS.items():
        if key in head and not _is(head[key], kind):
            raise ConfigError(f"preset.{key} = {head[key]!r}: expected {_KIND_TEXT[kind]}",
                              where=str(path), value=head[key])
    tuned = data.get("tuned_for", {})
    if not isinstance(tuned, dict):
        raise ConfigError(f"tuned_for = {tuned!r}: expected a table [tuned_for] (robot, "
                          f"trajectory, torque_limit, theta0_scale, sensor, …)",
                          where=str(path), value=tuned)
    for key, kind in TUNED_FOR_KEYS.items():
        if key in tuned and not _is(tuned[key], kind):
            raise ConfigError(f"tuned_for.{key} = {tuned[key]!r}: expected {_KIND_TEXT[kind]}",
                              where=str(path), value=tuned[key])
    for key, value in data["gains"].items():
        values = value if isinstance(value, list) else [value]
        if not values or not all(is_finite_number(v) for v in values):
            raise ConfigError(f"gains.{key} = {value!r}: expected a number or a list of numbers",
                              where=str(path))
    return PresetFile(name=str(head.get("name", path.stem)),
                      controller=str(head.get("controller", "adaptive_oft")),
                      gains=dict(data["gains"]), tuned_for=dict(tuned),
                      description=str(head.get("description", "")),
                      command=str(head.get("command", "")), path=path,
                      extra={k: head[k] for k in EXTRA_KEYS if k in head})


HEAD_KEYS = {"name": "str", "controller": "str", "description": "str", "command": "str",
             "written_by": "str", "trials": "int", "settled": "bool"}
"""The keys of ``[preset]`` and their kinds (``written_by``, ``trials``, ``settled``: what
`oft tune` records of the study a preset comes from)."""
EXTRA_KEYS = ("written_by", "trials", "settled")
TUNED_FOR_KEYS = {"robot": "str", "trajectory": "str", "torque_limit": "numbers",
                  "theta0_scale": "number", "sensor": "table", "monte_carlo": "int",
                  "duration": "number", "dt": "number", "adapt_friction": "str",
                  "plant": "table"}
"""The ``[tuned_for]`` keys oft reads, and their kinds (other keys are kept as they are)."""
_KIND_TEXT = {"str": "a string", "int": "a whole number", "bool": "true or false",
              "number": "a finite number", "numbers": "a list of finite numbers",
              "table": "a table"}


def _is(value, kind: str) -> bool:
    return {"str": lambda: isinstance(value, str),
            "int": lambda: isinstance(value, int) and not isinstance(value, bool),
            "bool": lambda: isinstance(value, bool),
            "number": lambda: is_finite_number(value),
            "numbers": lambda: isinstance(value, list) and all(is_finite_number(v)
                                                                for v in value),
            "table": lambda: isinstance(value, dict)}[kind]()


def bundled_preset_names() -> list[str]:
    """Names of the bundled presets (the two-link arm's: seed, recommended, high_gamma)."""
    return sorted(p.stem for p in BUNDLED_DIR.glob("*.toml"))


def bundled_preset(name: str) -> PresetFile:
    """A bundled preset by name, or `ConfigError` listing the valid names."""
    path = BUNDLED_DIR / f"{name}.toml"
    if name not in bundled_preset_names():
        raise ConfigError(f"unknown preset {name!r}; valid: {bundled_preset_names()} (or a "
                          f"preset file)", value=name, valid=bundled_preset_names())
    return load_preset_file(path)
