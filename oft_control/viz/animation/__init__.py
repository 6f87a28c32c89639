"""Browser animation of a `SimResult` with meshcat: a live scene on a loopback server, or one
self-contained offline HTML file.

The scene shows the arm as simulated (the URDF's visual geometry and colours, else one colour
per link) standing on a floor, a translucent cyan *ghost* of the desired trajectory q_d(t),
the path of the tip (purple solid: simulated, green dashed: desired), a legend, and a camera
aimed at the motion that frames all of it. Several runs on one clock share a page, side by
side or overlaid in per-run colours. Motion is a meshcat ``Animation`` decimated
to at most `AnimationOptions.fps` frames per second, so the browser plays it in real time and
the meshcat panel ("Open Controls" → Animations) has play/pause and a time scrubber.

This is the only module of oft_control that imports meshcat (lazily, inside functions), and it
is not imported by the core.

Offline HTML (`export_html`) needs no server: the scene is recorded by an in-process meshcat
"window" and written as one file with meshcat's viewer script inlined. Opening ``FILE.html``
plays the motion; ``FILE.html#t=2.5`` opens paused at t = 2.5 s (used by the browser test and
handy for pointing a colleague at a moment).

Live viewing (`serve_live`) starts meshcat's ZMQ/web bridge as a child process bound to
127.0.0.1 only (meshcat 0.3.2 listens on all interfaces by default), and makes sure the child
never outlives us: it is terminated in a ``finally``/``atexit``/SIGTERM handler, and the child
itself exits when its parent dies (``PR_SET_PDEATHSIG`` on Linux plus a parent-pid watchdog).

The package: `options` (AnimationOptions, colours), `frames` (which robot, tip frame,
decimation), `tracks` (runs on one clock, poses), `geometry` (meshes, tubes, floor),
`camera`, `scene` (build_scene), `page` (the page, ``template.html``), `html` (offline file),
`server` (the live loopback server; ``python -m oft_control.viz.animation.server --serve`` is
its child process), `live` (a run drawn while it computes).
"""

from ..._lazy import attach

_EXPORTS = {
    "AnimationOptions": "options", "resolve_robot": "frames", "tip_frame_name": "frames",
    "frame_indices": "frames", "check_robot_files": "frames", "visual_models": "geometry",
    "CameraView": "camera", "fit_camera": "camera", "SceneSummary": "scene",
    "build_scene": "scene", "scene_html": "html", "export_html": "html",
    "check_html_target": "html", "check_html_robot": "html", "written_by_oft": "html",
    "HTML_MARKER": "html", "MeshcatServer": "server", "connect": "server",
    "serve_live": "server", "LOOPBACK": "options", "DEFAULT_WEB_PORT": "options",
    "resolve_robots": "frames", "RunSummary": "scene", "live_viewer": "server",
    "serve_until": "server", "LiveStream": "live", "check_shared_clock": "tracks",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = attach(globals(), _EXPORTS)
