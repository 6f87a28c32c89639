"""A saved result as CSV files, one per signal group, for the user's own tools.

Files (each: ``#`` comment lines saying where it comes from, then one header row of
``name [unit]`` columns, then one row per sample, numbers written with 17 significant digits
so that they read back to the same float64):

* ``joints.csv`` — ``t [s]`` and per joint q, q_desired, error = q_desired − q, v,
  v_desired, tau_cmd, tau_applied (rad, rad/s, N·m; m, m/s, N for prismatic joints);
  the torque limits are a comment line.
* ``parameters.csv`` — ``t [s]`` and θ̂ₖ of the adaptive law (the controller's
  parametrisation, mixed SI units, e.g. kg, kg·m, kg·m²); θ true is a comment line.
  Not written when the controller adapts nothing.
* ``controller.csv`` — ``t [s]``, the velocity filter's output ϑ per joint and the
  controller state zₖ (dimensionless as used in the law's tanh; z in the units of Y_dᵀ q̃).

pandas reads each file with ``pandas.read_csv(path, comment="#")`` (columns named as in the
header row, e.g. ``df["q.shoulder [rad]"]``; a ``#`` in a joint name is written as ``_``).
This module imports no plotting library.
"""

from __future__ import annotations

import csv
import io
import logging
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ..errors import ResultError
from .sim_result import SimResult

log = logging.getLogger(__name__)

EXPORT_FORMATS = ("csv",)
"""Formats of `export_result`."""
CSV_FILES = ("joints.csv", "parameters.csv", "controller.csv")
"""The files `export_csv` may write."""
PANDAS_HINT = 'pandas.read_csv(path, comment="#")'
"""How pandas reads an exported file (repeated in every file's comment lines)."""


def joint_units(result: SimResult) -> list[tuple[str, str]]:
    """(position unit, effort unit) of every joint: ("m", "N") for prismatic joints of the
    URDF recorded in the result's config, ("rad", "N·m") otherwise (also when unreadable)."""
    n = result.q.shape[1]
    names = [result.joint_names[i] if i < len(result.joint_names) else f"joint {i + 1}"
             for i in range(n)]
    prismatic: set[str | None] = set()                  # a nameless joint: None
    robot = result.config.get("robot") if isinstance(result.config, dict) else None
    urdf = robot.get("urdf") if isinstance(robot, dict) else None
    if urdf:
        try:
            root = ET.parse(urdf).getroot()
            prismatic = {j.get("name") for j in root.iter("joint") if j.get("type") == "prismatic"}
        except (OSError, ET.ParseError):
            prismatic = set()
    return [("m", "N") if name in prismatic else ("rad", "N·m") for name in names]


def _safe_name(name: str) -> str:
    """A joint name for a column header: ``#`` (the comment character) becomes ``_``."""
    return name.replace("#", "_").replace("\n", " ")


def _table(header: list[str], columns: list[np.ndarray], comments: list[str]) -> bytes:
    """CSV bytes: comment lines, the header row (quoted where needed), rows of %.17g."""
    text = io.StringIO()
    for line in comments:
        text.write(f"# {line}\n")
    csv.writer(text, lineterminator="\n").writerow(header)
    data = np.column_stack([np.asarray(c, dtype=float).reshape(len(columns[0]), -1)
                            for c in columns])
    np.savetxt(text, data, fmt="%.17g", delimiter=",")
    return text.getvalue().encode("utf-8")


def export_csv(result: SimResult, source: str = "") -> dict[str, bytes]:
    """The CSV files of `result` (name → bytes); `source` names the result in the comments."""
    config = result.config if isinstance(result.config, dict) else {}
    robot, controller = config.get("robot"), config.get("controller")
    robot = robot if isinstance(robot, dict) else {}
    controller = controller if isinstance(controller, dict) else {}
    n = result.q.shape[1]
    names = [_safe_name(result.joint_names[i]) if i < len(result.joint_names) else f"joint{i + 1}"
             for i in range(n)]
    units = joint_units(result)
    head = [f"oft_control result {source or '(unsaved)'}: robot {robot.get('name', '?')}, "
            f"controller {controller.get('name', '?')}, {len(result.t)} samples, "
            f"status {result.status}",
            f"read with {PANDAS_HINT}"]
    t = result.t
    velocity = [f"{u}/s" for u, _ in units]
    groups = (("q", result.q, [u for u, _ in units]),
              ("q_desired", result.q_desired, [u for u, _ in units]),
              ("error", result.tracking_error, [u for u, _ in units]),
              ("v", result.v, velocity), ("v_desired", result.qd_desired, velocity),
              ("tau_cmd", result.tau_cmd, [e for _, e in units]),
              ("tau_applied", result.tau_applied, [e for _, e in units]))
    header, columns = ["t [s]"], [t]
    for label, values, unit in groups:
        for i in range(n):
            header.append(f"{label}.{names[i]} [{unit[i]}]")
            columns.append(values[:, i])
    limits = ", ".join(f"{names[i]} {result.torque_limit[i]:.17g} {units[i][1]}"
                       for i in range(n))
    files = {"joints.csv": _table(header, columns, head + [
        "error = q_desired − q; v is the true velocity (evaluation only: the controller "
        "measures q)", f"torque limits: {limits}"])}
    p = result.theta_hat.shape[1]
    if p:
        truth = ", ".join(f"{x:.17g}" for x in result.theta_true)
        files["parameters.csv"] = _table(
            ["t [s]"] + [f"theta_hat.{k + 1} [SI]" for k in range(p)],
            [t, result.theta_hat],
            head + ["θ̂ of the adaptive law, in the controller's parametrisation (mixed SI "
                    "units: kg, kg·m, kg·m², …)", f"theta_true: {truth}"])
    else:
        log.info("%s: the controller adapts no parameter: no parameters.csv", source)
    nz = result.controller_state.shape[1]
    files["controller.csv"] = _table(
        ["t [s]"] + [f"filter_output.{names[i]} [1]" for i in range(n)]
        + [f"z.{k + 1} [1]" for k in range(nz)],
        [t, result.filter_output, result.controller_state],
        head + ["filter_output = ϑ of the velocity filter (zeros when the controller has "
                "none); z = the controller's state"])
    return files


def export_result(folder: Path, out: Path | None = None, fmt: str = "csv") -> list[Path]:
    """Export the result in `folder` (verified by `load_result`) into `out` (default: the
    result folder itself, listed in its manifest); return the paths written.

    Never overwrites a file oft_control did not write (`storage.write_owned_files`).
    """
    from .storage import load_result, write_owned_files

    if fmt not in EXPORT_FORMATS:
        raise ResultError(f"export format {fmt!r} is not supported; valid: {list(EXPORT_FORMATS)}",
                          value=fmt, valid=list(EXPORT_FORMATS))
    result = load_result(folder)
    files = export_csv(result, str(folder))
    return write_owned_files(Path(folder) if out is None else Path(out), files)
