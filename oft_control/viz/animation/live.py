"""A run drawn on the live meshcat server while it computes, then left playable.

`LiveStream` is the simulation's ``on_step(t, q)`` observer (see `simulation.simulate`): it
places the arm at the plant's q(t) and the ghost at q_d(t), and writes a status line
("computing: t = 3.20 s of 20 s") in the page's legend. It sends at most `rate_hz` updates per
wall-clock second (the rest return at once), so the arm moves as fast as the run computes;
with `pace` it also waits so that simulated time runs at most `pace` × real time (1: real
time; this slows the run on purpose). `busy_s` is the time spent drawing, i.e. what the live
view cost the simulation. `LiveRun` adds the server: started before the run, the finished
animation drawn on it after the run and served until Ctrl-C.
"""

from __future__ import annotations

import json
import logging
import time
from contextlib import AbstractContextManager

import numpy as np

from ...model.robot import Robot
from .camera import _set_camera, fit_camera
from .frames import tip_frame_name
from .geometry import _add_geometry, _floor, _tube, link_colour, visual_models
from .options import (
    DESIRED_PATH_DASH,
    DESIRED_PATH_RGB,
    GHOST_RGBA,
    PATH_WIDTH,
    ROOT,
    AnimationOptions,
)
from .scene import _css
from .tracks import pose_layer

log = logging.getLogger(__name__)

STATUS_NODE = f"{ROOT}/status"
"""Scene node whose ``oft_status`` property the page shows above the legend."""


class LiveStream:
    """Stream a run's arm to the visualizer `vis` as it is computed (an ``on_step`` observer).

    Args:
        vis (meshcat.Visualizer): a meshcat visualizer (of a live server).
        robot: the simulated robot.
        desired_t: the times of the desired trajectory sampled over the run, s (K,).
        desired_q: the desired joint positions at those times, rad (K, nq): the ghost's motion
            and what the camera frames before the run exists.
        q0: the plant's initial joint positions, rad.
        duration_s: the run's duration, s (for the status line).
        rate_hz: most updates per wall-clock second (1–60).
        pace: None (as fast as the run computes), else at most `pace` simulated seconds per
            wall-clock second.
    """

    def __init__(self, vis, robot: Robot, desired_t: np.ndarray, desired_q: np.ndarray,
                 q0: np.ndarray, duration_s: float, options: AnimationOptions = AnimationOptions(),
                 rate_hz: float = 20.0, pace: float | None = None) -> None:
        import pinocchio as pin

        options = options.validated()
        self.vis, self.robot, self.duration_s = vis, robot, float(duration_s)
        self.desired_t = np.asarray(desired_t, float)
        self.desired_q = np.asarray(desired_q, float)
        self.period_s, self.pace = 1.0 / float(rate_hz), pace
        self.visual, ghost_model = visual_models(robot)
        self.ghost_model = ghost_model if options.ghost else None
        tip = tip_frame_name(robot, options.tip_frame)
        ghost = pose_layer(robot, ghost_model, self.desired_q, tip)
        arm0 = pose_layer(robot, self.visual, np.asarray(q0, float)[None], tip)

        vis["/Background"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        vis["/Grid"].set_property("visible", False)
        vis[ROOT].delete()
        self.arm_nodes = _add_geometry(vis, f"{ROOT}/run0/arm", self.visual)
        for node, seq in zip(self.arm_nodes, arm0.poses):
            if node is not None:
                vis[node].set_transform(seq[0])
        self.ghost_nodes = []
        if self.ghost_model is not None:
            self.ghost_nodes = _add_geometry(vis, f"{ROOT}/run0/ghost", ghost_model,
                                             GHOST_RGBA, moving_only=True)
            for node, seq in zip(self.ghost_nodes, ghost.poses):
                if node is not None:
                    vis[node].set_transform(seq[0])         # at q_d(0) until the run starts
        extent = float(np.ptp(ghost.tip, axis=0).max())
        vis[f"{ROOT}/run0/paths/tip_desired"].set_object(_tube(
            ghost.tip, DESIRED_PATH_RGB, PATH_WIDTH * max(extent, 0.05),
            dash=DESIRED_PATH_DASH * max(extent, 1e-6)))
        world = np.vstack([ghost.joints, arm0.joints, ghost.tip])
        lo, hi = world.min(axis=0), world.max(axis=0)
        half = 0.5 * float(max(hi[0] - lo[0], hi[1] - lo[1])) + 0.25 * float(np.ptp(world, 0).max())
        _floor(vis, f"{ROOT}/floor", (lo[:2] + hi[:2]) / 2, max(half, 0.1),
               min(ghost.lowest_z, arm0.lowest_z))
        self.camera = fit_camera(world)
        _set_camera(vis, self.camera)
        colours = list(dict.fromkeys(_css(link_colour(go)) for go in self.visual.geometryObjects))
        items = [{"kind": "arm", "colours": colours[:6], "text": "arm, as it is computed"}]
        if self.ghost_model is not None:
            items.append({"kind": "ghost", "colour": _css(GHOST_RGBA, GHOST_RGBA[3] + 0.2),
                          "text": "ghost: desired q_d(t)"})
        items.append({"kind": "dashed", "colour": _css(DESIRED_PATH_RGB),
                      "text": "tip path, desired"})
        vis[f"{ROOT}/legend"].set_property("oft_legend", json.dumps(
            {"items": items, "labels": [], "duration_s": self.duration_s}))
        self._model, self._data = robot.model, robot.model.createData()
        self._gdata = self.visual.createData()
        self._ghost_data = ghost_model.createData()
        self._pin = pin
        self._paths = {n: vis[n].path for n in self.arm_nodes + self.ghost_nodes if n is not None}
        self.updates, self.busy_s, self.last_t = 0, 0.0, -1.0
        self._last_sent = -np.inf
        self._started: float | None = None
        self._pending = False
        self.status("waiting for the run to start")

    def status(self, text: str) -> None:
        """Show `text` above the page's legend."""
        self.flush()
        self.vis[STATUS_NODE].set_property("oft_status", text)

    def flush(self) -> None:
        """Wait for the server's answer to the last update (before sending anything else)."""
        if self._pending:
            from .server import collect_answer

            collect_answer(self.vis)
            self._pending = False

    def __call__(self, t: float, q: np.ndarray) -> None:
        """The ``on_step`` observer: draw the arm at q (rad) and the ghost at q_d(t)."""
        now = time.perf_counter()
        if self._started is None:
            self._started = now
        if self.pace is not None:
            wait = self._started + t / self.pace - now
            if wait > 0:
                time.sleep(wait)
                now = time.perf_counter()
        if now - self._last_sent < self.period_s:
            return
        self._last_sent = now
        self.draw(t, q)

    def draw(self, t: float, q: np.ndarray) -> None:
        """Draw the arm at q (rad) and the ghost at q_d(t) now (not throttled)."""
        start = time.perf_counter()
        q = np.asarray(q, float)
        from meshcat.commands import SetProperty, SetTransform

        from .server import send_batch

        pin, model, data = self._pin, self._model, self._data
        layers = [(self.arm_nodes, self.visual, self._gdata, q)]
        if self.ghost_model is not None:
            k = int(np.clip(np.searchsorted(self.desired_t, t), 0, len(self.desired_t) - 1))
            layers.append((self.ghost_nodes, self.ghost_model, self._ghost_data,
                           self.desired_q[k]))
        commands = []
        for nodes, gmodel, gdata, qk in layers:
            pin.forwardKinematics(model, data, qk)
            pin.updateGeometryPlacements(model, data, gmodel, gdata)
            for j, (node, go) in enumerate(zip(nodes, gmodel.geometryObjects)):
                if node is not None and go.parentJoint != 0:
                    commands.append(SetTransform(gdata.oMg[j].homogeneous, self._paths[node]))
        commands.append(SetProperty("oft_status", f"computing: t = {t:.2f} s of "
                                    f"{self.duration_s:g} s", self.vis[STATUS_NODE].path))
        self.flush()                  # the answer to the previous update (long since sent)
        send_batch(self.vis, commands, wait=False)
        self._pending = True
        self.updates += 1
        self.last_t = t
        self.busy_s += time.perf_counter() - start


class LiveRun:
    """A live server for a run: started now, the arm streamed while the run computes
    (`stream` is the ``on_step`` observer), the finished animation served by `finish`."""

    def __init__(self, robot: Robot, trajectory, q0: np.ndarray, duration_s: float,
                 port: int | None = None, pace: float | None = None,
                 options: AnimationOptions = AnimationOptions()) -> None:
        from .server import live_viewer

        times = np.linspace(0.0, duration_s, max(2, int(duration_s * 30) + 1))
        self._context: AbstractContextManager | None = live_viewer(port)
        self.server, self.vis = self._context.__enter__()
        try:
            self.stream = LiveStream(self.vis, robot, times, trajectory.evaluate(times).q, q0,
                                     duration_s, options, pace=pace)
        except BaseException:
            self.close()
            raise
        self.robot, self.options = robot, options
        self.url = self.server.web_url

    def overhead(self, loop_s: float) -> str:
        """What the live view cost: updates sent and the drawing time against the run's time
        loop (`loop_s`, s, the result's ``wall_time_s``; drawing happens inside it)."""
        self.stream.flush()
        share = 100 * self.stream.busy_s / loop_s if loop_s > 0 else 0.0
        return (f"live view: {self.stream.updates} updates, {self.stream.busy_s:.3f} s drawing "
                f"inside the {loop_s:.2f} s time loop ({share:.1f} %)")

    def finish(self, result, serve_for_s: float | None = None, on_ready=None):
        """Draw the finished run's animation and serve it (`serve_for_s` s, or until Ctrl-C);
        the server is stopped on every way out."""
        from .server import draw_scene, serve_until

        try:
            self.stream.flush()
            summary = draw_scene(self.vis, [result], [self.robot], self.options)
            if on_ready is not None:
                on_ready(self.url, summary)
            serve_until(self.server, serve_for_s)
            return summary
        finally:
            self.close()

    def close(self) -> None:
        """Stop the server (idempotent)."""
        context, self._context = getattr(self, "_context", None), None
        if context is not None:
            context.__exit__(None, None, None)
