"""Which robot a result shows, which frame is the tip, and which samples become frames."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np

from ...errors import ConfigError, ResultError, RobotLoadError
from ...model.catalog import load_robot
from ...model.robot import Robot
from ...results.sim_result import SimResult

log = logging.getLogger(__name__)


# --- robot and frames -----------------------------------------------------------------------

def _recorded_robot(info: dict) -> Robot:
    """The robot a result's ``config["robot"]`` describes.

    The name is used only when it loads the very URDF that was recorded (a bundled or
    example-robot-data arm); otherwise the recorded URDF path is loaded, so a user's
    ``x/ur5.urdf`` is never drawn as example-robot-data's UR5. The viewer needs no torque
    limits and no integrity checks, so the recorded limits are passed and checks are off.
    """
    name, urdf = info.get("name"), info.get("urdf")
    limits = info.get("torque_limit_Nm")
    dirs = tuple(d for d in info.get("package_dirs") or () if Path(d).is_dir())
    locked = info.get("locked_joints") or None
    errors = []
    if name:
        try:
            candidate = load_robot(name, effort_limit=limits, check=False, package_dirs=dirs,
                                   lock_joints=locked)
            if not urdf or (candidate.urdf_path and Path(urdf).resolve()
                            == Path(candidate.urdf_path).resolve()):
                return candidate
        except (RobotLoadError, ConfigError) as exc:
            errors.append(str(exc))
    if urdf:
        try:
            return load_robot(urdf, effort_limit=limits, check=False, package_dirs=dirs,
                              lock_joints=locked)
        except (RobotLoadError, ConfigError) as exc:
            errors.append(str(exc))
    raise ResultError(
        f"cannot tell which robot this result shows (config robot name {name!r}, urdf "
        f"{urdf!r}): {'; '.join(errors) or 'no robot in the configuration'}; "
        f"pass the robot explicitly (oft animate --robot NAME_OR_URDF)")


def resolve_robot(result: SimResult, robot: Robot | str | Path | None = None) -> Robot:
    """The robot to draw `result` with.

    `robot` may be a `Robot`, a name/URDF path for `load_robot`, or None: then the result's own
    configuration says which robot it was (``config["robot"]["name"]``, falling back to
    ``config["robot"]["urdf"]``), and its files must still have the digest the result
    recorded (`check_robot_files`). Raises `ResultError` if that cannot be loaded, changed
    since the run, or does not match the result's joint count.
    """
    if isinstance(robot, Robot):
        chosen = robot
    elif robot is not None:
        chosen = load_robot(robot)
    else:
        info = result.config.get("robot", {}) if isinstance(result.config, dict) else {}
        chosen = check_robot_files(info, _recorded_robot(info))
    n = result.q.shape[1] if result.q.ndim == 2 else -1
    if n != chosen.nq:
        raise ResultError(f"the result has {n} joint positions per sample but robot "
                          f"{chosen.name!r} has nq = {chosen.nq}; pass the right --robot")
    return chosen


def resolve_robots(results: list[SimResult], robot=None) -> list[Robot]:
    """`resolve_robot` of each result: `robot` is one for all (a `Robot`, name, URDF or None:
    each result's recorded robot) or a list with one per result."""
    robots = list(robot) if isinstance(robot, (list, tuple)) else [robot] * len(results)
    if len(robots) != len(results):
        raise ConfigError(f"{len(robots)} robots given for {len(results)} results; give one "
                          f"for all or one per result")
    return [resolve_robot(r, rb) for r, rb in zip(results, robots)]


def check_robot_files(info: dict, robot: Robot) -> Robot:
    """`robot` if its URDF and meshes still have the digest ``info["files_digest"]`` that the
    result recorded, else `ResultError` (drawing it would show geometry the run did not use).
    A result without a recorded digest (older versions) is drawn with a warning."""
    from ...results.provenance import robot_files_digest

    recorded = info.get("files_digest")
    if recorded is None:
        log.warning("the result records no digest of its robot files; if %s changed since "
                    "the run, the animation shows the changed geometry", robot.urdf_path)
        return robot
    try:
        now = robot_files_digest(robot.urdf_path, robot.package_dirs)
    except (OSError, ValueError, SyntaxError) as exc:
        now = f"unreadable ({exc})"
    if now != recorded:
        raise ResultError(f"the robot files of this result changed since the run: "
                          f"{robot.urdf_path} and its meshes have digest {now}, the result "
                          f"recorded {recorded}; the animation would draw geometry the run did "
                          f"not use. Restore the files, or pass --robot {robot.urdf_path} to "
                          f"draw it with the current files anyway")
    return robot


def tip_frame_name(robot: Robot, requested: str | None = None) -> str:
    """The frame whose path is drawn: `requested`, else ``tip``, else the model's last frame."""
    names = [f.name for f in robot.model.frames]
    if requested is not None:
        if requested not in names:
            raise ConfigError(f"frame {requested!r} is not in robot {robot.name!r}; "
                              f"frames are {names}")
        return requested
    return "tip" if "tip" in names else names[-1]


def frame_indices(t: np.ndarray, fps: float, max_frames: int = 1800) -> tuple[np.ndarray, float]:
    """Sample indices that decimate the time grid `t` (s) to `fps` frames/s.

    Returns the indices (nearest sample at k/fps, the last sample included) and the frame rate
    actually used, which is lowered if the run would need more than `max_frames` frames.
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise ResultError(f"the result's time grid has shape {t.shape}; expected (N,) with N ≥ 1")
    duration = float(t[-1] - t[0])
    if duration <= 0:
        return np.zeros(1, dtype=int), fps
    if duration * fps + 1 > max_frames:
        new_fps = (max_frames - 1) / duration
        log.warning("%.1f s at %g frames/s would need %d frames; using %.2f frames/s",
                    duration, fps, int(duration * fps) + 1, new_fps)
        fps = new_fps
    n_frames = int(math.floor(duration * fps + 1e-9)) + 1
    targets = t[0] + np.arange(n_frames) / fps
    idx = np.clip(np.searchsorted(t, targets), 0, t.size - 1)
    prev = np.clip(idx - 1, 0, t.size - 1)
    idx = np.where(np.abs(t[prev] - targets) <= np.abs(t[idx] - targets), prev, idx)
    if idx[-1] != t.size - 1 and t[-1] - t[idx[-1]] > 0.5 / fps:
        idx = np.append(idx, t.size - 1)
    return idx, fps


def _finite_rows(result: SimResult) -> int:
    """Number of leading samples whose q and q_d are finite (a diverged run may end in NaN)."""
    ok = np.isfinite(result.q).all(axis=1) & np.isfinite(result.q_desired).all(axis=1)
    if not ok.any() or not ok[0]:
        raise ResultError("the result has no finite joint positions to animate")
    bad = np.flatnonzero(~ok)
    return int(bad[0]) if bad.size else int(ok.size)
