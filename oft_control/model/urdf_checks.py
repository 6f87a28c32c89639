"""The element rules of a URDF, checked on its XML before any parser builds a model: joint
types, required names and elements, unique names, well-formed finite numbers, ``<mimic>`` and
``<inertial>``; and the one form of a URDF problem (`RobotLoadError` naming the file)."""

from __future__ import annotations

import math
from pathlib import Path

from ..errors import RobotLoadError, format_number

MOVING_TYPES = ("revolute", "continuous", "prismatic")
"""URDF joint types of a fixed-base arm (one degree of freedom each)."""
REFUSED_TYPES = ("floating", "planar")
"""URDF joint types that make a floating or multi-dof base: refused."""
INERTIA_ATTRIBUTES = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
"""The six attributes a URDF ``<inertia>`` must have (kg·m², about the centre of mass)."""


def _fail(path: Path, problem: str) -> RobotLoadError:
    return RobotLoadError(f"{path}: {problem}")


_NUMBERS = {"origin": {"xyz": 3, "rpy": 3}, "axis": {"xyz": 3}, "mass": {"value": 1},
            "inertia": {k: 1 for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")},
            "limit": {"lower": 1, "upper": 1, "effort": 1, "velocity": 1}}


def _check_elements(path: Path, root) -> None:
    """Required names and elements, unique names, and well-formed numbers, naming the element."""
    if not root.get("name"):
        raise _fail(path, "the <robot> element has no name attribute")
    seen: dict[str, set] = {"link": set(), "joint": set()}
    joint_names = [j.get("name") for j in root.findall("joint")]
    for kind in ("link", "joint"):
        for element in root.findall(kind):
            name = element.get("name")
            if not name:
                raise _fail(path, f"a <{kind}> (line {element.sourceline}) has no name attribute")
            if name in seen[kind]:
                raise _fail(path, f"{kind} name {name!r} is used twice (line {element.sourceline})")
            seen[kind].add(name)
            owner = f"{kind} {name!r}"
            if kind == "joint":
                kinds = MOVING_TYPES + REFUSED_TYPES + ("fixed",)
                if element.get("type") not in kinds:
                    raise _fail(path, f"{owner}: type {element.get('type')!r} is not a URDF "
                                      f"joint type {list(kinds)}")
                for role in ("parent", "child"):
                    tag = element.find(role)
                    if tag is None or not tag.get("link"):
                        raise _fail(path, f"{owner} has no <{role} link=\"…\"/> element")
                _check_mimic(path, element, owner, joint_names)
            else:
                _check_inertial(path, element, owner)
            for tag, attributes in _NUMBERS.items():
                for sub in element.iter(tag):
                    for attribute, count in attributes.items():
                        text = sub.get(attribute)
                        if text is None:
                            continue
                        try:
                            values = [float(x) for x in text.split()]
                        except ValueError:
                            values = []
                        shown = text if len(text) <= 40 or count > 1 else format_number(text)
                        shown = _clip(shown)
                        if len(values) != count:
                            raise _fail(path, f"{owner}: <{tag} {attribute}=\"{shown}\"> needs "
                                              f"{count} number{'s' if count > 1 else ''} "
                                              f"(line {sub.sourceline})")
                        if (tag, attribute) != ("limit", "effort") and not all(
                                math.isfinite(v) for v in values):
                            hint = (" (a joint without position limits is type=\"continuous\")"
                                    if attribute in ("lower", "upper") else "")
                            raise _fail(path, f"{owner}: <{tag} {attribute}=\"{shown}\"> must be "
                                              f"finite{hint} (line {sub.sourceline})")
                        if (tag, attribute) == ("limit", "velocity") and values[0] < 0:
                            raise _fail(path, f"{owner}: <limit velocity=\"{shown}\"> must be ≥ 0 "
                                              f"(rad/s or m/s) (line {sub.sourceline})")


def _clip(text: str, chars: int = 40) -> str:
    """Attribute text shortened to `chars` characters for a message."""
    return text if len(text) <= chars else text[:chars - 1] + "…"


def _check_mimic(path: Path, joint, owner: str, joint_names: list) -> None:
    """Refuse a ``<mimic>`` of a joint that does not exist (`mimic_joints` lists the others:
    the loader refuses them unless they are locked)."""
    mimic = joint.find("mimic")
    if mimic is None:
        return
    target = mimic.get("joint")
    if not target or target not in joint_names:
        others = [n for n in joint_names if n != joint.get("name")]
        shown = ", ".join(repr(n) for n in others[:8]) + (", …" if len(others) > 8 else "")
        raise _fail(path, f"{owner}: <mimic joint=\"{_clip(str(target or ''))}\"> names no "
                          f"joint of this URDF (joints: [{shown}]); mimic joints are not "
                          f"supported anyway: remove the <mimic> (line {mimic.sourceline})")


def mimic_joints(root) -> dict[str, str]:
    """Joints with a ``<mimic>``, each with ``mimics 'shoulder' (multiplier -0.5, offset 0)``."""
    out = {}
    for joint in root.findall("joint"):
        mimic = joint.find("mimic")
        if mimic is not None and joint.get("type") in MOVING_TYPES:
            out[joint.get("name")] = (f"mimics {mimic.get('joint')!r} (multiplier "
                                      f"{format_number(mimic.get('multiplier', '1'))}, offset "
                                      f"{format_number(mimic.get('offset', '0'))})")
    return out


def _check_inertial(path: Path, link, owner: str) -> None:
    """An ``<inertial>`` needs ``<mass value>`` and an ``<inertia>`` with all six attributes."""
    inertial = link.find("inertial")
    if inertial is None:
        return
    mass = inertial.find("mass")
    if mass is None or mass.get("value") is None:
        raise _fail(path, f"{owner}: <inertial> has no <mass value=\"…\"/> (kg) "
                          f"(line {inertial.sourceline})")
    inertia = inertial.find("inertia")
    if inertia is None:
        raise _fail(path, f"{owner}: <inertial> has no <inertia> element (needs "
                          f"{', '.join(INERTIA_ATTRIBUTES)}, kg·m²) (line {inertial.sourceline})")
    absent = [a for a in INERTIA_ATTRIBUTES if inertia.get(a) is None]
    if absent:
        raise _fail(path, f"{owner}: <inertia> has no {', '.join(absent)} attribute"
                          f"{'s' if len(absent) > 1 else ''} (needs all of "
                          f"{', '.join(INERTIA_ATTRIBUTES)}, kg·m²) (line {inertia.sourceline})")
