"""Runs on one clock: which samples become frames, where every drawn body is at each frame.

A page shows one or several runs on one timeline. They must share a clock: the same start
time and the same planned duration (a run that diverged and stopped early is shown frozen at
its last finite sample). The frame rate is common to all runs and lowered so that all runs
together stay within `AnimationOptions.max_frames` frames.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from ...errors import ResultError
from ...model.robot import Robot
from ...results.sim_result import SimResult
from .frames import _finite_rows, tip_frame_name

log = logging.getLogger(__name__)

CLOCK_TOLERANCE_S = 1e-6
"""Start times and durations of runs on one page may differ by at most this, s."""


@dataclass
class Layer:
    """One drawn copy of a robot (the arm or the ghost) along a motion."""

    nodes: list[str]            # node names relative to the run's folder, model order
    poses: np.ndarray           # (nodes, F, 4, 4) world placements, m
    tip: np.ndarray             # (F, 3) tip positions, m
    joints: np.ndarray          # (K, 3) joint origins and geometry bounding-box corners at
                                # up to 100 of the frames, m (what the camera must see)
    lowest_z: float             # lowest point any of its geometry reaches, m (world z)


@dataclass
class Track:
    """One run of the page: its samples at the page's frames and its drawn layers."""

    label: str
    robot: Robot
    tip_frame: str
    q: np.ndarray               # (F, nq) rad, at the page's frames
    q_desired: np.ndarray       # (F, nq) rad
    end_s: float                # time of its last finite sample, s (from its start)
    stopped_early: bool


def run_duration(result: SimResult) -> float:
    """The planned duration of a run, s (its configuration's, else its time grid's)."""
    sim = result.config.get("simulation", {}) if isinstance(result.config, dict) else {}
    planned = sim.get("duration") if isinstance(sim, dict) else None
    if isinstance(planned, (int, float)) and math.isfinite(planned) and planned > 0:
        return float(planned)
    t = np.asarray(result.t, float)
    return float(t[-1] - t[0]) if t.size else 0.0


def check_shared_clock(results: list[SimResult], labels: list[str]) -> float:
    """The common duration of `results`, s, or `ResultError` naming the runs that differ."""
    starts = [float(np.asarray(r.t, float)[0]) for r in results]
    durations = [run_duration(r) for r in results]
    for name, values, unit in (("start at", starts, "s"), ("last", durations, "s")):
        if max(values) - min(values) > CLOCK_TOLERANCE_S:
            listing = ", ".join(f"{lab}: {v:g} {unit}" for lab, v in zip(labels, values))
            raise ResultError(
                f"these runs cannot share one clock: they {name} different times ({listing}); "
                f"a page shows runs of one start time and duration (e.g. the runs of one "
                f"experiment) — animate the others on their own pages")
    return durations[0]


def page_frames(results: list[SimResult], duration: float, fps: float,
                max_frames: int) -> tuple[np.ndarray, float, list[np.ndarray]]:
    """(frame times from the start, s; frame rate; each run's sample index per frame).

    The rate is `fps`, lowered so that len(results) × frames ≤ `max_frames`. Frame k shows
    each run's sample nearest to k/fps (the last finite one once a run has stopped).
    """
    per_run = max(2, int(max_frames) // len(results))
    if duration > 0 and duration * fps + 1 > per_run:
        new_fps = (per_run - 1) / duration
        log.warning("%d run(s) of %.1f s at %g frames/s would need %d frames; using %.2f "
                    "frames/s (at most %d frames in all)", len(results), duration, fps,
                    len(results) * (int(duration * fps) + 1), new_fps, max_frames)
        fps = new_fps
    n = int(math.floor(duration * fps + 1e-9)) + 1 if duration > 0 else 1
    times = np.arange(n) / fps
    if duration > 0 and duration - times[-1] > 0.5 / fps:
        times = np.append(times, duration)
    indices = []
    for r in results:
        t = np.asarray(r.t, float)[:_finite_rows(r)]
        rel = t - t[0]
        idx = np.clip(np.searchsorted(rel, times), 0, rel.size - 1)
        prev = np.clip(idx - 1, 0, rel.size - 1)
        idx = np.where(np.abs(rel[prev] - times) <= np.abs(rel[idx] - times), prev, idx)
        indices.append(idx)
    return times, fps, indices


def make_track(result: SimResult, robot: Robot, idx: np.ndarray, label: str,
               tip_frame: str | None) -> Track:
    """The run `result` at the sample indices `idx` of the page's frames."""
    n_ok = _finite_rows(result)
    if n_ok < result.t.size:
        log.warning("run %s becomes non-finite at t = %.3f s; animating up to there", label,
                    result.t[n_ok])
    t = np.asarray(result.t, float)
    return Track(label, robot, tip_frame_name(robot, tip_frame), result.q[idx],
                 result.q_desired[idx], float(t[n_ok - 1] - t[0]),
                 n_ok < t.size or result.status != "ok")


def pose_layer(robot: Robot, gmodel, qs: np.ndarray, tip_frame: str) -> Layer:
    """World placements of every object of `gmodel` and the tip at each configuration."""
    import pinocchio as pin

    model, data, gdata = robot.model, robot.model.createData(), gmodel.createData()
    tip_id = model.getFrameId(tip_frame)
    n_obj = len(gmodel.geometryObjects)
    poses = np.empty((n_obj, len(qs), 4, 4))
    tip = np.empty((len(qs), 3))
    corners = [_local_box(go) for go in gmodel.geometryObjects]
    lowest = math.inf
    stride = max(1, len(qs) // 100)
    joints: list[np.ndarray] = []
    for k, q in enumerate(qs):
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        pin.updateGeometryPlacements(model, data, gmodel, gdata)
        tip[k] = data.oMf[tip_id].translation
        if k % stride == 0:
            joints.extend(np.array(m.translation) for m in data.oMi)
        for j in range(n_obj):
            poses[j, k] = gdata.oMg[j].homogeneous
            box = corners[j]
            if box is not None:
                world = box @ poses[j, k, :3, :3].T + poses[j, k, :3, 3]
                lowest = min(lowest, float(world[:, 2].min()))
                if k % stride == 0:
                    joints.extend(world)
            else:
                lowest = min(lowest, float(poses[j, k, 2, 3]))
    names = [go.name for go in gmodel.geometryObjects]
    return Layer(names, poses, tip, np.array(joints).reshape(-1, 3),
                 min(lowest, float(tip[:, 2].min())))


def _local_box(geom_obj) -> np.ndarray | None:
    """The 8 corners (m, object frame) of the object's bounding box, or None."""
    geom = geom_obj.geometry
    try:
        geom.computeLocalAABB()
        lo, hi = np.asarray(geom.aabb_local.min_, float), np.asarray(geom.aabb_local.max_, float)
    except (AttributeError, RuntimeError):
        return None
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        return None
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                     for z in (lo[2], hi[2])])
