"""A user's own desired trajectory: a CSV of q(t) or TOML waypoints, fitted by a B-spline.

The adaptive law needs q_d, q̇_d, q̈_d and the jerk q⃛_d (for Ẏ_d), so the samples are fitted
by a degree-7 B-spline (scipy.interpolate), whose derivatives are continuous to the sixth
order, at rest at both ends (q̇_d = q̈_d = q⃛_d = 0 at the first and the last sample):

* ``smoothing = 0`` (the default of waypoints): the spline interpolates every sample
  (`scipy.interpolate.make_interp_spline` with the rest conditions as boundary conditions).
* ``smoothing = Δ > 0`` s (the default of a CSV: 0.1 s): least squares on uniform knots Δ apart
  (a regression spline: detail faster than ≈ Δ is averaged out, so the noise of a recording
  does not reach the jerk); the rest conditions tie the first and last four coefficients.

Times are shifted so that the first sample is t = 0; after the last sample the trajectory
holds its final posture (at rest, so the extension is as smooth as the spline). Formats
(docs/trajectories.md):

* CSV: a header row with ``t`` (s) and one ``q_<joint>`` column (rad) per controlled joint,
  named as in the URDF, in any order; other columns are ignored with a warning; lines that
  start with ``#`` are comments.
* TOML: a ``[trajectory]`` table with ``[[trajectory.waypoints]]`` entries ``t = …`` (s) and
  ``q = […]`` (rad, joint order) or ``file = "…csv"`` (relative to the TOML file), and
  optionally ``smoothing`` (s).
"""

from __future__ import annotations

import hashlib
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import ConfigError
from .trajectory import TrajectorySample

log = logging.getLogger(__name__)

DEGREE = 7
"""Degree of the fitted B-spline: its jerk is C⁴-continuous."""
REST_ORDERS = (1, 2, 3)
"""Derivatives that are zero at both ends (velocity, acceleration, jerk)."""
CSV_SMOOTHING = 0.1
"""Default knot spacing of a CSV fit, s (a least-squares fit; 0 interpolates)."""
DEVIATION_WARNING = 0.01
"""A fit farther than this from a sample (rad) is reported as a warning."""
TRAJECTORY_KEYS = ("file", "waypoints", "smoothing")
"""Keys of a trajectory TOML file's ``[trajectory]`` table."""


@dataclass(frozen=True)
class SplineFit:
    """What was fitted: method, degree, knots, smoothing (s), worst deviation from a sample."""

    method: str
    degree: int
    num_knots: int
    smoothing_s: float
    samples: int
    end_time_s: float
    max_deviation_rad: float
    deviation_joint: str
    deviation_time_s: float
    time_shift_s: float = 0.0

    def summary(self) -> str:
        """One line for the run summary."""
        how = ("interpolating" if self.method == "interpolation"
               else f"least squares, knots {self.smoothing_s:g} s apart")
        text = (f"degree-{self.degree} B-spline, {how}, {self.num_knots} knots, "
                f"{self.samples} samples over {self.end_time_s:g} s, at rest at both ends; "
                f"max deviation {self.max_deviation_rad:.1e} rad ({self.deviation_joint} at "
                f"t = {self.deviation_time_s:.3g} s)")
        if self.time_shift_s:
            text += f"; times shifted by {-self.time_shift_s:g} s"
        return text

    def to_dict(self) -> dict:
        """JSON-ready copy."""
        return dict(self.__dict__)


@dataclass(frozen=True, eq=False)
class SplineTrajectory:
    """q_d(t) as a B-spline (knots, coefficients) with its first three derivatives.

    Attributes:
        name: label used in results and the CLI (the file's name, or ``waypoints``).
        knots: the spline's knot vector, s.
        coefficients: B-spline coefficients, rad, shape (len(knots) − degree − 1, n).
        degree: the spline's degree.
        joint_names: the controlled joints, in q order.
        fit: what was fitted (`SplineFit.to_dict`).
        sources: SHA-256 of each file read, by path.
    """

    name: str
    knots: np.ndarray
    coefficients: np.ndarray
    degree: int = DEGREE
    joint_names: tuple[str, ...] = ()
    fit: dict = field(default_factory=dict)
    sources: dict = field(default_factory=dict)
    _splines: tuple = field(init=False, repr=False, compare=False)   # q_d … q⃛_d, __post_init__

    def __post_init__(self) -> None:
        from scipy.interpolate import BSpline

        object.__setattr__(self, "knots", np.asarray(self.knots, dtype=float))
        object.__setattr__(self, "coefficients", np.asarray(self.coefficients, dtype=float))
        k, c = self.degree, self.coefficients
        if self.knots.ndim != 1 or c.ndim != 2 or c.shape[0] != self.knots.size - k - 1 \
                or self.knots[0] != 0.0 or np.any(np.diff(self.knots) < 0):
            raise ConfigError(f"trajectory {self.name!r}: expected knots from t = 0 on, "
                              f"non-decreasing, and coefficients of shape (knots − degree − 1, "
                              f"n); got {self.knots.shape} and {c.shape}")
        spline = BSpline(self.knots, self.coefficients, self.degree, extrapolate=False)
        object.__setattr__(self, "_splines",
                           tuple(spline.derivative(k) if k else spline for k in range(4)))

    @property
    def num_joints(self) -> int:
        """Number of joints n."""
        return self.coefficients.shape[1]

    @property
    def end_time(self) -> float:
        """Time of the last sample, s (the final posture is held afterwards)."""
        return float(self.knots[-1])

    @property
    def offset(self) -> np.ndarray:
        """The start posture q_d(0), rad (where gains are sized, like a multi-sine's offset)."""
        return self.evaluate(0.0).q

    @property
    def fit_summary(self) -> str:
        """What was fitted, in one line."""
        return SplineFit(**self.fit).summary() if self.fit else "B-spline"

    def evaluate(self, t) -> TrajectorySample:
        """Position and its first three time derivatives at time(s) t (s); the start posture
        before t = 0 and the final posture after the last sample, both at rest."""
        t_arr = np.asarray(t, dtype=float)
        tt = np.atleast_1d(t_arr)
        inside = (tt >= 0.0) & (tt <= self.end_time)
        clipped = np.clip(tt, 0.0, self.end_time)
        values = [np.asarray(s(clipped)) for s in self._splines]
        for k in (1, 2, 3):
            values[k][~inside] = 0.0
        if t_arr.ndim == 0:
            return TrajectorySample(*(v[0] for v in values))
        return TrajectorySample(*values)

    def to_dict(self) -> dict:
        """A JSON-ready description (reproduces the trajectory with `from_dict`)."""
        return {"type": "spline", "name": self.name, "knots": self.knots.tolist(),
                "coefficients": self.coefficients.tolist(), "degree": self.degree,
                "joint_names": list(self.joint_names), "fit": dict(self.fit),
                "sources": dict(self.sources)}

    @classmethod
    def from_dict(cls, d: dict) -> "SplineTrajectory":
        """Inverse of `to_dict`."""
        return cls(d["name"], d["knots"], d["coefficients"], d["degree"],
                   tuple(d["joint_names"]), dict(d["fit"]), dict(d["sources"]))

    def __getstate__(self) -> dict:            # pickled without the derived splines
        return {k: v for k, v in self.__dict__.items() if k != "_splines"}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.__post_init__()


def trajectory_from_dict(d: dict):
    """The trajectory a result's ``config["trajectory"]`` (a `to_dict`) describes."""
    from .trajectory import MultiSineTrajectory

    kinds: dict[str, type[SplineTrajectory] | type[MultiSineTrajectory]] = {
        "spline": SplineTrajectory, "multisine": MultiSineTrajectory}
    if not isinstance(d, dict) or d.get("type") not in kinds:
        kind = d.get("type") if isinstance(d, dict) else d
        raise ConfigError(f"not a trajectory description: type {kind!r}; "
                          f"valid: {sorted(kinds)}")
    return kinds[d["type"]].from_dict(d)


# --- fitting ----------------------------------------------------------------------------------

def _check_samples(t: np.ndarray, q: np.ndarray, joint_names, where: str) -> None:
    """Refuse NaN, too few samples and times that do not increase, naming joint and time."""
    if t.ndim != 1 or q.ndim != 2 or q.shape[0] != t.size:
        raise ConfigError(f"{where}: expected times (N,) and positions (N, n); got "
                          f"{t.shape} and {q.shape}")
    if t.size < 2:
        raise ConfigError(f"{where}: {t.size} sample(s); a trajectory needs at least 2 "
                          f"(a start and an end)", value=t.size, valid=">= 2")
    if not np.all(np.isfinite(t)):
        row = int(np.flatnonzero(~np.isfinite(t))[0])
        raise ConfigError(f"{where}: time of sample {row + 1} is {t[row]}: expected a finite "
                          f"number (s)")
    bad = np.argwhere(~np.isfinite(q))
    if bad.size:
        row, j = (int(x) for x in bad[0])
        raise ConfigError(f"{where}: {joint_names[j]} is {q[row, j]} at t = {t[row]:g} s "
                          f"(sample {row + 1}): expected a finite position (rad)")
    steps = np.diff(t)
    if np.any(steps <= 0):
        row = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise ConfigError(f"{where}: time goes from {t[row - 1]:g} s to {t[row]:g} s at sample "
                          f"{row + 1}: times must increase strictly")


def _rest_spline(t: np.ndarray, q: np.ndarray, spacing: float, where: str):
    """Least-squares degree-7 spline on knots ≈ `spacing` apart with v = a = j = 0 at both
    ends: the first and the last four coefficients are tied (they then have zero differences,
    which is exactly the rest condition of a clamped B-spline)."""
    from scipy.interpolate import BSpline
    from scipy.linalg import LinAlgError, cho_factor, cho_solve

    k = DEGREE
    span = t[-1]
    intervals = max(1, math.ceil(span / spacing - 1e-9))
    interior = np.linspace(0.0, span, intervals + 1)[1:-1]
    knots = np.concatenate([np.zeros(k + 1), interior, np.full(k + 1, span)])
    ncoef = knots.size - k - 1
    tie = len(REST_ORDERS) + 1
    free = ncoef - 2 * (tie - 1)
    expand = np.zeros((ncoef, free))           # c = expand @ d
    expand[:tie, 0] = 1.0
    expand[tie:ncoef - tie, 1:free - 1] = np.eye(free - 2)
    expand[ncoef - tie:, free - 1] = 1.0
    design = BSpline.design_matrix(t, knots, k) @ expand
    normal = design.T @ design
    try:
        factor = cho_factor(normal)
        rank_ok = np.min(np.abs(np.diag(factor[0]))) > 1e-10 * np.max(np.abs(np.diag(factor[0])))
    except LinAlgError:
        rank_ok = False
    if not rank_ok:
        raise ConfigError(f"{where}: {t.size} samples are too few for knots {spacing:g} s "
                          f"apart (some knot intervals hold no sample): use a larger smoothing "
                          f"or smoothing = 0 (interpolate every sample)", value=spacing)
    coefficients = expand @ cho_solve(factor, design.T @ q)
    return knots, coefficients


def fit_spline(t, q, joint_names, smoothing: float = 0.0, name: str = "waypoints",
               sources: dict | None = None, where: str = "trajectory") -> SplineTrajectory:
    """Fit samples q(t) (rad, (N, n)) at times t (s, (N,)) by a degree-7 B-spline at rest at
    both ends: interpolating (`smoothing` = 0) or least squares on knots `smoothing` s apart.

    Warns when the fit is more than `DEVIATION_WARNING` rad from a sample.
    """
    from scipy.interpolate import make_interp_spline

    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    joint_names = tuple(joint_names)
    if q.ndim == 2 and len(joint_names) != q.shape[1]:
        raise ConfigError(f"{where}: {q.shape[1]} positions per sample but "
                          f"{len(joint_names)} joints {list(joint_names)}")
    _check_samples(t, q, joint_names, where)
    if not (math.isfinite(smoothing) and smoothing >= 0):
        raise ConfigError(f"{where}: smoothing = {smoothing!r}: expected a knot spacing ≥ 0 s "
                          f"(0 interpolates every sample)", value=smoothing, valid=">= 0")
    shift = float(t[0])
    t = t - shift
    if smoothing == 0:
        rest = [(order, np.zeros(q.shape[1])) for order in REST_ORDERS]
        spline = make_interp_spline(t, q, k=DEGREE, bc_type=(rest, rest), axis=0)
        knots, coefficients = spline.t, spline.c
        method = "interpolation"
    else:
        knots, coefficients = _rest_spline(t, q, smoothing, where)
        method = "least squares"
    traj = SplineTrajectory(name, knots, coefficients, DEGREE, joint_names, {}, dict(sources or {}))
    deviation = np.abs(traj.evaluate(t).q - q)
    row, j = np.unravel_index(int(np.argmax(deviation)), deviation.shape)
    fit = SplineFit(method, DEGREE, int(np.unique(knots).size), float(smoothing), int(t.size),
                    float(t[-1]), float(deviation[row, j]), joint_names[j], float(t[row]), shift)
    if fit.max_deviation_rad > DEVIATION_WARNING:
        log.warning("%s: the fitted trajectory is %.3g rad from the samples (%s at t = %.3g s), "
                    "more than %g rad: a smaller smoothing follows the samples more closely; "
                    "samples that are not at rest at the first or last time cannot be followed "
                    "there", where, fit.max_deviation_rad, fit.deviation_joint,
                    fit.deviation_time_s, DEVIATION_WARNING)
    object.__setattr__(traj, "fit", fit.to_dict())
    return traj


def check_limits(traj: SplineTrajectory, lower, upper, velocity_limit, duration: float,
                 dt: float = 1e-3) -> None:
    """Refuse a fitted trajectory that leaves the position limits (rad) or exceeds the
    velocity limits (rad/s) on [0, duration], naming the joint, the time and the value.
    Limits that are not finite, or velocity limits ≤ 0, are not checked."""
    t = np.linspace(0.0, duration, int(round(duration / dt)) + 1)
    s = traj.evaluate(t)
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    vmax = np.asarray(velocity_limit, float)
    names = traj.joint_names or tuple(f"joint {i + 1}" for i in range(traj.num_joints))
    checks = (("below its lower position limit", s.q < lower, s.q, lower, "rad"),
              ("above its upper position limit", s.q > upper, s.q, upper, "rad"),
              ("faster than its velocity limit", (np.abs(s.qd) > vmax) & (vmax > 0),
               np.abs(s.qd), vmax, "rad/s"))
    for text, over, value, limit, unit in checks:
        if np.any(over):
            row, j = (int(x) for x in np.argwhere(over)[0])
            raise ConfigError(f"trajectory {traj.name!r}: {names[j]} is {text} at "
                              f"t = {t[row]:.3f} s ({value[row, j]:.4g} {unit}, limit "
                              f"{limit[j]:.4g} {unit})", value=float(value[row, j]),
                              valid=float(limit[j]))


# --- files ------------------------------------------------------------------------------------

def file_digest(path: Path) -> str:
    """SHA-256 of a file, or ConfigError naming it."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError as exc:
        raise ConfigError(f"trajectory file {str(path)!r} cannot be read: "
                          f"{exc.strerror or exc}") from None


def read_csv(path: Path, joint_names) -> tuple[np.ndarray, np.ndarray]:
    """(t, q) of a CSV with a ``t`` column and one ``q_<joint>`` column per joint."""
    import csv

    where = str(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:   # a spreadsheet's BOM too
            rows = [r for r in csv.reader(f) if r and any(c.strip() for c in r)
                    and not r[0].lstrip().startswith("#")]
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"trajectory file {where!r} cannot be read: "
                          f"{getattr(exc, 'strerror', None) or exc}") from None
    if not rows:
        raise ConfigError(f"{where}: empty; expected a header row t,q_<joint>,… and samples")
    header = [c.strip() for c in rows[0]]
    wanted = ["t"] + [f"q_{name}" for name in joint_names]
    missing = [c for c in wanted if c not in header]
    extra = [c for c in header if c not in wanted]
    if missing:
        raise ConfigError(f"{where}: no column {', '.join(missing)}; expected a header with t "
                          f"(s) and {', '.join(wanted[1:])} (rad, any order)"
                          + (f"; found also {', '.join(extra)}" if extra else ""),
                          value=header, valid=wanted)
    dup = sorted({c for c in wanted if header.count(c) > 1})
    if dup:
        raise ConfigError(f"{where}: column {dup[0]} appears twice")
    if extra:
        log.warning("%s: ignoring the columns %s (a trajectory reads t and %s)", where,
                    ", ".join(extra), ", ".join(wanted[1:]))
    columns = [header.index(c) for c in wanted]
    data = np.empty((len(rows) - 1, len(wanted)))
    for r, row in enumerate(rows[1:]):
        for c, col in enumerate(columns):
            try:
                data[r, c] = float(row[col])
            except (IndexError, ValueError):
                cell = row[col] if col < len(row) else "(missing)"
                raise ConfigError(f"{where}: line {r + 2}, column {wanted[c]}: {cell!r} is not "
                                  f"a number") from None
    return data[:, 0], data[:, 1:]


def waypoint_samples(waypoints, num_joints: int, where: str) -> tuple[np.ndarray, np.ndarray]:
    """(t, q) of a list of ``{t = …, q = […]}`` tables."""
    if not isinstance(waypoints, (list, tuple)) or not waypoints:
        raise ConfigError(f"{where}.waypoints: expected a list of tables {{t = …, q = […]}}")
    t, q = [], []
    for i, w in enumerate(waypoints):
        here = f"{where}.waypoints[{i}]"
        if isinstance(w, (list, tuple)) and len(w) == 2:
            w = {"t": w[0], "q": w[1]}
        if not isinstance(w, dict) or set(w) != {"t", "q"}:
            raise ConfigError(f"{here}: expected a table with keys t (s) and q (rad, one per "
                              f"joint); got {w!r}")
        qs = w["q"]
        if not isinstance(w["t"], (int, float)) or isinstance(w["t"], bool):
            raise ConfigError(f"{here}.t = {w['t']!r}: expected a number (s)")
        if not isinstance(qs, (list, tuple)) or len(qs) != num_joints or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in qs):
            raise ConfigError(f"{here}.q = {qs!r}: expected {num_joints} numbers (rad, one per "
                              f"joint)", value=qs, valid=num_joints)
        t.append(float(w["t"]))
        q.append([float(x) for x in qs])
    return np.array(t), np.array(q)


def load_trajectory_table(table: dict, joint_names, base: Path | None = None,
                          where: str = "trajectory", sources: dict | None = None,
                          name: str | None = None) -> SplineTrajectory:
    """The trajectory of a ``[trajectory]`` table with ``file`` or ``waypoints`` and
    optionally ``smoothing``; a relative ``file`` is relative to `base`."""
    unknown = sorted(set(table) - set(TRAJECTORY_KEYS))
    if unknown:
        raise ConfigError(f"{where}: unknown key {unknown[0]!r}; valid keys: "
                          f"{list(TRAJECTORY_KEYS)}")
    if ("file" in table) == ("waypoints" in table):
        raise ConfigError(f"{where}: give file = \"….csv\" or [[trajectory.waypoints]], "
                          f"exactly one")
    smoothing = table.get("smoothing")
    if smoothing is not None and (isinstance(smoothing, bool)
                                  or not isinstance(smoothing, (int, float))):
        raise ConfigError(f"{where}.smoothing = {smoothing!r}: expected a number ≥ 0 (s)")
    if "waypoints" in table:
        t, q = waypoint_samples(table["waypoints"], len(joint_names), where)
        return fit_spline(t, q, joint_names, float(smoothing or 0.0), name or "waypoints",
                          sources, where)
    path = Path(table["file"]) if isinstance(table["file"], str) else None
    if path is None or path.suffix.lower() != ".csv":
        raise ConfigError(f"{where}.file = {table['file']!r}: expected the path of a .csv file")
    if base is not None and not path.is_absolute():
        path = base / path
    return load_csv(path, joint_names, CSV_SMOOTHING if smoothing is None else float(smoothing),
                    sources, name)


def load_csv(path, joint_names, smoothing: float = CSV_SMOOTHING,
             sources: dict | None = None, name: str | None = None) -> SplineTrajectory:
    """The fitted trajectory of a CSV file (see the module docstring), named `name` (default
    the file's stem)."""
    path = Path(path)
    sources = {**(sources or {}), str(path): file_digest(path)}
    t, q = read_csv(path, joint_names)
    return fit_spline(t, q, joint_names, smoothing, name or path.stem, sources, str(path))


def load_trajectory_file(path, joint_names, smoothing: float | None = None) -> SplineTrajectory:
    """The trajectory of a ``.csv`` or ``.toml`` file (relative paths in a TOML file are
    relative to its folder); `smoothing` (s), when given, replaces the file's or the default."""
    import tomllib

    path = Path(path).expanduser()
    if path.suffix.lower() == ".csv":
        return load_csv(path, joint_names, CSV_SMOOTHING if smoothing is None else smoothing)
    if path.suffix.lower() != ".toml":
        raise ConfigError(f"trajectory file {str(path)!r}: expected a .csv or .toml file")
    digest = file_digest(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"trajectory file {str(path)!r} cannot be read: {exc}") from None
    table = data.get("trajectory")
    if set(data) != {"trajectory"} or not isinstance(table, dict):
        raise ConfigError(f"{path}: expected one [trajectory] table (with file = \"….csv\" or "
                          f"[[trajectory.waypoints]]); found {sorted(data)}")
    if smoothing is not None:
        table = {**table, "smoothing": smoothing}
    return load_trajectory_table(table, joint_names, path.parent, f"{path}: trajectory",
                                 {str(path): digest}, name=path.stem)


def trajectory_file_digests(path) -> dict:
    """SHA-256 of the files a trajectory file makes a run read (a TOML file and its CSV)."""
    import tomllib

    path = Path(path).expanduser()
    out = {str(path): file_digest(path)}
    if path.suffix.lower() == ".toml":
        try:
            table = tomllib.loads(path.read_text()).get("trajectory", {})
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise ConfigError(f"trajectory file {str(path)!r} cannot be read: {exc}") from None
        if isinstance(table, dict) and isinstance(table.get("file"), str):
            inner = Path(table["file"])
            inner = inner if inner.is_absolute() else path.parent / inner
            out[str(inner)] = file_digest(inner)
    return out
