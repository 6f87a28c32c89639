"""The scene of one or several results on one clock: arms, ghosts of the desired trajectory,
tip paths, the floor, the camera, the legend and the animation."""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field

import numpy as np

from ...model.engines import DEFAULT_ENGINE
from ...model.robot import Robot
from ...results.sim_result import SimResult
from .camera import CameraView, _set_camera, fit_camera, lane_axis, view_direction
from .geometry import _add_geometry, _floor, _tube, link_colour, visual_models
from .options import (
    DESIRED_PATH_DASH,
    DESIRED_PATH_RGB,
    GHOST_RGBA,
    MAX_RUNS,
    PATH_WIDTH,
    ROOT,
    RUN_PALETTE,
    TIP_PATH_RGB,
    AnimationOptions,
)
from .tracks import Layer, check_shared_clock, make_track, page_frames, pose_layer

log = logging.getLogger(__name__)


@dataclass
class RunSummary:
    """What `build_scene` drew for one run (world positions include its lane's offset)."""

    label: str
    offset: np.ndarray          # (3,) m, where its lane sits
    colour: tuple | None        # its overlay colour (RGB), None in its URDF colours
    arm_nodes: list[str]
    ghost_nodes: list[str]
    tip_path: np.ndarray        # (F, 3) simulated tip positions at the frames, m
    desired_tip_path: np.ndarray
    end_s: float                # its last finite sample, s from the start
    stopped_early: bool


@dataclass
class SceneSummary:
    """What `build_scene` drew, for tests and messages (the first run's fields at the top)."""

    camera: CameraView
    fps: float
    n_frames: int
    duration_s: float
    tip_frame: str
    arm_nodes: list[str]
    ghost_nodes: list[str]
    tip_path: np.ndarray        # (F, 3) simulated tip positions of the first run, m
    desired_tip_path: np.ndarray
    runs: list[RunSummary] = field(default_factory=list)
    floor_z: float = 0.0        # height of the floor, m
    grid_spacing: float = 0.0   # of the floor's grid, m
    layout: str = "side"
    legend: dict = field(default_factory=dict)


def _as_list(value, n: int, what: str) -> list:
    items = list(value) if isinstance(value, (list, tuple)) else [value] * n
    if len(items) != n:
        raise ValueError(f"{len(items)} {what} for {n} results")
    return items


def run_label(result: SimResult, index: int) -> str:
    """A short label of a run: its controller (and preset), else ``run N``."""
    cfg = result.config if isinstance(result.config, dict) else {}
    spec = cfg.get("run_spec") or {}
    ctrl = (cfg.get("controller") or {}).get("name") or spec.get("controller")
    if not ctrl:
        return f"run {index + 1}"
    plant = (spec.get("plant") or {}).get("engine")
    return f"{ctrl}" + (f" ({plant})" if plant and plant != DEFAULT_ENGINE else "")


def build_scene(vis, result: SimResult | list[SimResult], robot: Robot | list[Robot],
                options: AnimationOptions = AnimationOptions(),
                labels: list[str] | None = None) -> SceneSummary:
    """Draw `result` (one or several runs on one clock) into the meshcat visualizer `vis` and
    attach the animation (plays on load). `robot` is one per result (or one for all)."""
    import meshcat.animation

    options = options.validated()
    results = list(result) if isinstance(result, (list, tuple)) else [result]
    if not 1 <= len(results) <= MAX_RUNS:
        raise ValueError(f"{len(results)} results; a page shows 1 to {MAX_RUNS}")
    robots = _as_list(robot, len(results), "robots")
    labels = list(labels) if labels else [run_label(r, i) for i, r in enumerate(results)]
    duration = check_shared_clock(results, labels)
    times, fps, idxs = page_frames(results, duration, options.fps, options.max_frames)
    frames = np.rint(times * fps).astype(int)
    if frames.size > 1:
        frames[-1] = max(frames[-1], frames[-2] + 1)
    tracks = [make_track(r, rb, ix, lab, options.tip_frame)
              for r, rb, ix, lab in zip(results, robots, idxs, labels)]
    overlay = options.layout == "overlay" and len(tracks) > 1

    layers = []                  # per track: (visual, ghost model, arm Layer, ghost Layer)
    for tr in tracks:
        visual, ghost_model = visual_models(tr.robot)
        arm = pose_layer(tr.robot, visual, tr.q, tr.tip_frame)
        ghost = pose_layer(tr.robot, ghost_model, tr.q_desired, tr.tip_frame)
        layers.append((visual, ghost_model, arm, ghost))
    shared_ghost = overlay and all(
        tr.robot.urdf_path == tracks[0].robot.urdf_path and tr.q_desired.shape ==
        tracks[0].q_desired.shape and np.allclose(tr.q_desired, tracks[0].q_desired)
        for tr in tracks)

    local = np.vstack([np.vstack([a.joints, a.tip, g.tip]) for _, _, a, g in layers])
    direction = view_direction(local)
    offsets = _lane_offsets(layers, direction) if not overlay else np.zeros((len(tracks), 3))

    vis["/Background"].set_property("visible", False)   # the page's white shows through
    vis["/Axes"].set_property("visible", False)
    vis["/Grid"].set_property("visible", False)         # oft draws its own floor
    vis[ROOT].delete()
    anim = meshcat.animation.Animation(default_framerate=fps)
    extent = float(np.ptp(np.vstack([np.vstack([a.tip, g.tip]) for _, _, a, g in layers]),
                          axis=0).max())
    width, dash = PATH_WIDTH * max(extent, 0.05), DESIRED_PATH_DASH * max(extent, 1e-6)
    summaries = []
    drawn: list[tuple[list, list]] = []      # each run's arm and ghost nodes (None: not drawn)
    for i, (tr, (visual, ghost_model, arm, ghost)) in enumerate(zip(tracks, layers)):
        folder = f"{ROOT}/run{i}"
        shift = np.eye(4)
        shift[:3, 3] = offsets[i]
        vis[folder].set_transform(shift)
        colour = RUN_PALETTE[i % len(RUN_PALETTE)] if overlay else None
        same = next((j for j in range(i) if tracks[j].robot.urdf_path == tr.robot.urdf_path
                     and len(layers[j][0].geometryObjects) == len(visual.geometryObjects)), None)
        arm_nodes = _add_geometry(vis, f"{folder}/arm", visual,
                                  None if colour is None else (*colour, 1.0),
                                  moving_only=overlay and i > 0,   # one base when overlaid
                                  copy_of=None if same is None else drawn[same][0])
        _animate(vis, anim, arm_nodes, arm, frames)
        ghost_nodes: list = []
        draw_ghost = options.ghost and (not shared_ghost or i == 0)
        if draw_ghost:
            ghost_nodes = _add_geometry(
                vis, f"{folder}/ghost", ghost_model, GHOST_RGBA, moving_only=True,
                copy_of=None if same is None or not drawn[same][1] else drawn[same][1])
            _animate(vis, anim, ghost_nodes, ghost, frames)
        drawn.append((arm_nodes, ghost_nodes))
        arm_nodes = [n for n in arm_nodes if n is not None]
        vis[f"{folder}/paths/tip"].set_object(_tube(arm.tip, colour or TIP_PATH_RGB, width))
        if not shared_ghost or i == 0:
            vis[f"{folder}/paths/tip_desired"].set_object(
                _tube(ghost.tip, DESIRED_PATH_RGB, width, dash=dash))
        ghost_nodes = [n for n in ghost_nodes if n is not None]
        summaries.append(RunSummary(tr.label, offsets[i], colour, arm_nodes, ghost_nodes,
                                    arm.tip + offsets[i], ghost.tip + offsets[i], tr.end_s,
                                    tr.stopped_early))

    world = np.vstack([np.vstack([a.joints, a.tip, g.tip, a.poses[:, 0, :3, 3]]) + off
                       for (_, _, a, g), off in zip(layers, offsets)])
    floor_z = min(min(a.lowest_z, g.lowest_z if options.ghost else a.lowest_z)
                  for _, _, a, g in layers)
    view = fit_camera(world, view_points=local)
    lo, hi = world.min(axis=0), world.max(axis=0)
    half = 0.5 * float(max(hi[0] - lo[0], hi[1] - lo[1])) + 0.25 * float(np.ptp(world, axis=0).max())
    spacing = _floor(vis, f"{ROOT}/floor", (lo[:2] + hi[:2]) / 2, max(half, 0.1), floor_z)
    _set_camera(vis, view)
    legend = _legend(tracks, layers, summaries, overlay, shared_ghost, options.ghost,
                     world, duration)
    vis[f"{ROOT}/legend"].set_property("oft_legend", json.dumps(legend))
    if anim.clips:
        vis.set_animation(anim, play=True, repetitions=1)
    first = summaries[0]
    return SceneSummary(view, fps, len(frames), float(times[-1]), tracks[0].tip_frame,
                        first.arm_nodes, first.ghost_nodes, first.tip_path,
                        first.desired_tip_path, summaries, floor_z, spacing,
                        "overlay" if overlay else "side", legend)


def _lane_offsets(layers, direction: np.ndarray) -> np.ndarray:
    """Offsets (m) that put the runs side by side along the view's right, centred, with a
    gap of a quarter of the widest run between neighbours."""
    n = len(layers)
    if n == 1:
        return np.zeros((1, 3))
    axis = lane_axis(direction)
    widths = []
    for _, _, a, g in layers:
        pts = np.vstack([a.joints, a.tip, g.tip, a.poses[:, 0, :3, 3]])
        widths.append(float(np.ptp(pts @ axis)))
    step = 1.25 * max(max(widths), 0.1)
    return np.array([(i - (n - 1) / 2) * step * axis for i in range(n)])


def _animate(vis, anim, nodes: list[str], layer: Layer, frames: np.ndarray) -> None:
    """Place each node at frame 0 and key its placements (bodies that never move: none)."""
    moving = []
    for node, seq in zip(nodes, layer.poses):
        if node is None:
            continue
        vis[node].set_transform(seq[0])
        if not np.allclose(seq, seq[0], atol=1e-9):      # a body that never moves (the base)
            moving.append((node, seq))
    for k, frame in enumerate(frames):
        if not moving:
            break
        with anim.at_frame(vis, int(frame)) as f:
            for node, seq in moving:
                f[node].set_transform(seq[k])


def _css(rgb, alpha: float = 1.0) -> str:
    r, g, b = (int(round(255 * float(c))) for c in rgb[:3])
    return f"rgba({r},{g},{b},{alpha:g})"


def _legend(tracks, layers, summaries, overlay: bool, shared_ghost: bool, ghost: bool,
            world: np.ndarray, duration: float) -> dict:
    """The page's legend (items with a swatch) and the labels drawn over each lane."""
    items: list[dict[str, str | list[str]]] = []
    if overlay:
        for s in summaries:
            items.append({"kind": "solid", "colour": _css(s.colour), "text":
                          f"{s.label}: arm and tip path" + _stopped(s)})
    else:
        visual = layers[0][0]
        colours = []
        for go in visual.geometryObjects:
            css = _css(link_colour(go))
            if css not in colours:
                colours.append(css)
        items.append({"kind": "arm", "colours": colours[:6], "text": "arm as simulated"})
        items.append({"kind": "solid", "colour": _css(TIP_PATH_RGB),
                      "text": "tip path, simulated"})
    if ghost:
        items.append({"kind": "ghost", "colour": _css(GHOST_RGBA, GHOST_RGBA[3] + 0.2),
                      "text": "ghost: desired q_d(t)"})
    items.append({"kind": "dashed", "colour": _css(DESIRED_PATH_RGB), "text": "tip path, desired"})
    labels = []
    if not overlay and len(summaries) > 1:
        top = float(world[:, 2].max())
        for s, (_, _, a, g) in zip(summaries, layers):
            pts = np.vstack([a.joints, a.tip, g.tip]) + s.offset
            centre = (pts.min(axis=0) + pts.max(axis=0)) / 2
            labels.append({"text": f"{s.label}{_stopped(s)}",
                           "anchor": [float(centre[0]), float(centre[1]), top]})
    return {"items": items, "labels": labels, "duration_s": duration}


def _stopped(s: RunSummary) -> str:
    return f" (stopped at t = {s.end_s:.2f} s)" if s.stopped_early else ""
