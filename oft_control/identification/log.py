"""Torque logs of an arm: the CSV format, reading with checks, and writing.

A log is a CSV file with a header line and one row per sample::

    t,q_<joint>,…,[dq_<joint>,…],tau_<joint>,…

``t`` in s (increasing, may be unevenly spaced), ``q_<joint>`` in rad, ``dq_<joint>`` in
rad/s (optional, all joints or none), ``tau_<joint>`` in N·m, one column per joint of the
robot named as in its URDF; other columns are ignored (and reported). Every check names the
file line (the header is line 1) and the column of the first bad value, before any fit.
"""

from __future__ import annotations

import csv
import logging
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ConfigError

log = logging.getLogger(__name__)

MAX_LOG_BYTES = 2 * 1024 ** 3
"""Largest log `read_log` accepts by default, bytes (a 1 kHz, 7-joint log of one hour is
about 1.2 GB); the size is checked before the file is read."""
POSITION_MARGIN = 0.1
"""How far (rad) a logged position may lie outside the URDF's limits before the log is
refused as another arm's (encoder offsets, a limit reached under load)."""


@dataclass(frozen=True)
class TorqueLog:
    """A checked log: N samples of n joints.

    Attributes:
        t: time, s (N,), strictly increasing.
        q: joint positions, rad (N, n).
        tau: joint torques, N·m (N, n).
        joint_names: the joints, in the robot's q order.
        dq: joint velocities, rad/s (N, n), or None when the log has none.
        source: the file it came from ("" when built in memory).
        ignored_columns: header columns that are not part of the format.
    """

    t: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    joint_names: tuple[str, ...]
    dq: np.ndarray | None = None
    source: str = ""
    ignored_columns: tuple[str, ...] = ()

    @property
    def num_samples(self) -> int:
        """Number of samples N."""
        return self.t.shape[0]

    @property
    def duration(self) -> float:
        """t_last − t_first, s."""
        return float(self.t[-1] - self.t[0])

    def sample_rate(self) -> float:
        """1 / median sample spacing, Hz."""
        return float(1.0 / np.median(np.diff(self.t)))

    def columns(self) -> list[str]:
        """The CSV header of this log."""
        names = ["t"] + [f"q_{j}" for j in self.joint_names]
        if self.dq is not None:
            names += [f"dq_{j}" for j in self.joint_names]
        return names + [f"tau_{j}" for j in self.joint_names]

    def slice(self, start: int, stop: int) -> "TorqueLog":
        """Samples start … stop − 1 as a log of their own."""
        def cut(a):
            return None if a is None else a[start:stop]
        return TorqueLog(self.t[start:stop], self.q[start:stop], self.tau[start:stop],
                         self.joint_names, cut(self.dq), self.source, self.ignored_columns)


def write_log(path, log_: TorqueLog) -> Path:
    """Write `log_` as CSV (format of this module) and return the path; an existing file is
    refused, and the file appears only when complete (written to a temporary name first)."""
    path = Path(path)
    if path.exists():
        raise ConfigError(f"{path} exists; oft writes a log only to a new file", where=str(path))
    data = [log_.t[:, None], log_.q] + ([log_.dq] if log_.dq is not None else []) + [log_.tau]
    table = np.hstack(data)
    tmp = path.with_name(f".{path.name}.partial")
    np.savetxt(tmp, table, delimiter=",", header=",".join(log_.columns()), comments="",
               fmt="%.10g")
    os.replace(tmp, path)
    return path


def read_log(path, joint_names, position_limits=None, max_bytes: int = MAX_LOG_BYTES
             ) -> TorqueLog:
    """Read and check a log for a robot with `joint_names` (in q order).

    Refused with a `ConfigError` naming the line and column: a file larger than `max_bytes`
    (checked before reading), a missing or empty header, missing joint columns (with the
    joints the log has, e.g. another arm's log), a row with the wrong number of fields, a
    value that is not a number, NaN or infinite values, time that does not increase, fewer
    than 20 samples, and (with `position_limits` = (lower, upper), rad) a position more than
    `POSITION_MARGIN` outside the robot's limits.
    """
    path = Path(path)
    where = str(path)
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise ConfigError(f"cannot read the log: {exc.strerror}", where=where) from None
    if size > max_bytes:
        raise ConfigError(f"the log has {size / 1e9:.3g} GB, more than the {max_bytes / 1e9:.3g} "
                          f"GB that oft reads (raise max_bytes / --max-log-gb to read it)",
                          where=where, value=size, valid=max_bytes)
    with path.open(newline="") as fh:
        header = next(csv.reader(fh), None)
    if not header:
        raise ConfigError("line 1: the log has no header (expected t,q_<joint>,…,tau_<joint>,…)",
                          where=where)
    header = [h.strip() for h in header]
    index = _column_index(header, list(joint_names), where)
    table = _parse_table(path, len(header), header, where)
    names = tuple(joint_names)
    t = table[:, index["t"]]
    q = table[:, index["q"]]
    tau = table[:, index["tau"]]
    dq = table[:, index["dq"]] if index["dq"] else None
    used = {"t"} | {f"{p}_{j}" for p in ("q", "tau") for j in names} | (
        {f"dq_{j}" for j in names} if dq is not None else set())
    ignored = tuple(h for h in header if h not in used)
    if ignored:
        log.info("%s: columns not used: %s", where, ", ".join(ignored))
    _check_time(t, where)
    if position_limits is not None:
        _check_positions(q, names, position_limits, where)
    return TorqueLog(t, q, tau, names, dq, where, ignored)


def _column_index(header: list[str], joints: list[str], where: str) -> dict:
    """Column numbers of t, q_*, dq_* (or []), tau_*; refuses missing or duplicate columns."""
    duplicates = sorted({h for h in header if header.count(h) > 1})
    if duplicates:
        raise ConfigError(f"line 1: column(s) {duplicates} appear more than once", where=where)
    pos = {h: i for i, h in enumerate(header)}
    if "t" not in pos:
        raise ConfigError(f"line 1: no time column 't' (header: {header[:6]}…)", where=where)
    missing = [f"{p}_{j}" for p in ("q", "tau") for j in joints if f"{p}_{j}" not in pos]
    if missing:
        logged = sorted({h.split("_", 1)[1] for h in header if h.startswith(("q_", "tau_"))})
        raise ConfigError(f"line 1: missing column(s) {missing}; the robot's joints are "
                          f"{joints}, the log has joints {logged} (a log of another arm?)",
                          where=where, value=missing, valid=joints)
    dq = [f"dq_{j}" for j in joints]
    have_dq = [c for c in dq if c in pos]
    if have_dq and len(have_dq) != len(dq):
        raise ConfigError(f"line 1: velocity columns for some joints only: missing "
                          f"{[c for c in dq if c not in pos]} (give dq_ for every joint or none)",
                          where=where)
    return {"t": pos["t"], "q": [pos[f"q_{j}"] for j in joints],
            "tau": [pos[f"tau_{j}"] for j in joints],
            "dq": [pos[c] for c in dq] if have_dq else []}


def _parse_table(path: Path, width: int, header: list[str], where: str) -> np.ndarray:
    """The numbers of the file (rows × width); the first malformed or non-finite cell is named."""
    try:
        table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, dtype=float)
    except ValueError:
        _raise_first_bad_cell(path, width, header, where)
        raise                              # unreachable: the scan finds the bad cell
    if table.shape[0] == 0:
        raise ConfigError("the log has a header but no samples", where=where)
    if table.shape[1] != width:
        raise ConfigError(f"line 2: {table.shape[1]} fields, the header has {width}", where=where)
    bad = ~np.isfinite(table)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        count = int(bad.any(axis=1).sum())
        raise ConfigError(f"line {row + 2}, column {header[col]!r}: value {table[row, col]} is "
                          f"not finite ({count} row(s) hold NaN or inf); remove or repair "
                          f"those rows", where=where, value=float(table[row, col]))
    if table.shape[0] < 20:
        raise ConfigError(f"the log has {table.shape[0]} samples; identification needs at "
                          f"least 20 (a few seconds at the loop rate)", where=where)
    return table


def _raise_first_bad_cell(path: Path, width: int, header: list[str], where: str) -> None:
    with path.open(newline="") as fh:
        reader = csv.reader(fh)
        next(reader)
        for line, row in enumerate(reader, start=2):
            if len(row) != width:
                raise ConfigError(f"line {line}: {len(row)} fields, the header has {width}",
                                  where=where)
            for col, cell in enumerate(row):
                try:
                    float(cell)
                except ValueError:
                    raise ConfigError(f"line {line}, column {header[col]!r}: {cell!r} is not a "
                                      f"number", where=where, value=cell) from None


def _check_time(t: np.ndarray, where: str) -> None:
    step = np.diff(t)
    bad = np.flatnonzero(step <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise ConfigError(f"line {k + 2}, column 't': time {t[k]:.9g} s does not increase "
                          f"(previous row {t[k - 1]:.9g} s; {bad.size} such row(s)); sort the "
                          f"log by time and drop repeated samples", where=where,
                          value=float(t[k]))


def _check_positions(q: np.ndarray, names, limits, where: str) -> None:
    lower, upper = (np.asarray(x, float) for x in limits)
    out = (q < lower - POSITION_MARGIN) | (q > upper + POSITION_MARGIN)
    if out.any():
        row, j = np.argwhere(out)[0]
        raise ConfigError(f"line {row + 2}, column 'q_{names[j]}': {q[row, j]:.4g} rad is "
                          f"outside the robot's limits [{lower[j]:.4g}, {upper[j]:.4g}] rad "
                          f"(by more than {POSITION_MARGIN} rad): a log of another arm, or of "
                          f"another URDF's zero?", where=where, value=float(q[row, j]),
                          valid=(float(lower[j]), float(upper[j])))
