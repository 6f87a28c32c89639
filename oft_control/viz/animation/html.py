"""One self-contained offline HTML file of a scene (meshcat's viewer inlined)."""

from __future__ import annotations

import base64
import logging
from pathlib import Path

from ...errors import ConfigError
from ...model.robot import Robot
from ...results.sim_result import SimResult
from .frames import resolve_robots
from .geometry import visual_models
from .options import AnimationOptions
from .page import page
from .scene import SceneSummary, build_scene

log = logging.getLogger(__name__)


# --- offline HTML ---------------------------------------------------------------------------

class _RecordingWindow:
    """A meshcat "window" that records commands instead of sending them to a server.

    `meshcat.Visualizer(window=_RecordingWindow())` then works as usual, and
    ``static_html()`` returns a self-contained page (meshcat's viewer script inlined) that
    replays the commands synchronously, in order, when opened. Floats are packed in single
    precision (≈ 1e-7 relative), which halves the file.
    """

    def __init__(self) -> None:
        self.commands: list[bytes] = []
        self.web_url = None

    def send(self, command) -> None:
        import umsgpack

        self.commands.append(umsgpack.packb(command.lower(), force_float_precision="single"))

    def get_scene(self) -> str:
        from meshcat.servers.zmqserver import VIEWER_ROOT

        script = Path(VIEWER_ROOT, "main.min.js").read_text(encoding="utf-8")
        blobs = ",\n".join('"' + base64.b64encode(c).decode("ascii") + '"' for c in self.commands)
        return page("<script>\n" + script + "\n</script>", "var commands = [\n" + blobs + "\n];\nreplay(commands);")

    def close(self) -> None:
        pass


def scene_html(result: SimResult | list[SimResult], robot=None,
               options: AnimationOptions = AnimationOptions(),
               labels: list[str] | None = None) -> tuple[str, SceneSummary]:
    """The self-contained HTML page of `result` (one run, or several on one clock) and what
    it contains. `robot`: a `Robot`/name/URDF for all, a list (one per result), or None (each
    result's recorded robot)."""
    import meshcat

    results = list(result) if isinstance(result, (list, tuple)) else [result]
    robots = resolve_robots(results, robot)
    vis = meshcat.Visualizer(window=_RecordingWindow())
    summary = build_scene(vis, results, robots, options, labels)
    return vis.static_html(), summary


HTML_MARKER = '<meta name="generator" content="oft_control animation">'
"""In the head of every HTML file `export_html` writes, beside the page's own SHA-256
(`results.stamp`): only such files, unedited, are overwritten."""


def written_by_oft(path: Path) -> bool:
    """True if `path` is an HTML file `export_html` wrote and nobody edited since (its bytes
    match the SHA-256 stamped in its head)."""
    from ...results.stamp import is_unedited

    return is_unedited(path)


def _carries_marker(path: Path) -> bool:
    try:
        with open(path, "rb") as fh:
            head = fh.read(1024).decode("utf-8", "replace")
    except OSError:
        return False
    return head.startswith("<!DOCTYPE html>") and ("oft_control animation" in head)


def check_html_target(path: Path) -> Path:
    """`path` if an HTML animation may be written there, else `ConfigError`.

    Allowed: a new file in a writable folder, or an HTML file oft_control wrote earlier and
    nobody edited (`written_by_oft`). Refused: a folder, any other existing file (an edited
    oft page and a page of an oft_control without the digest included), an over-long name.
    """
    from ...results import atomic

    path = atomic.check_name(Path(path), ConfigError)
    if path.is_dir():
        raise ConfigError(f"HTML output {str(path)!r} is a folder; give a file name like run.html")
    if path.exists() or path.is_symlink():
        if path.suffix.lower() not in (".html", ".htm"):
            raise ConfigError(f"HTML output {str(path)!r} exists and is not an .html file; "
                              f"refusing to overwrite it (give a new file name like run.html)")
        if path.is_symlink() or not written_by_oft(path):
            why = ("carries oft_control's generator tag but its bytes are not the ones "
                   "oft_control wrote (edited, or written by a version without a digest)"
                   if not path.is_symlink() and _carries_marker(path)
                   else "was not written by oft_control")
            raise ConfigError(f"HTML output {str(path)!r} exists and {why}; refusing to "
                              f"overwrite it (give a new file name, or move that file away)",
                              value=str(path))
    atomic.probe_writable(path.parent, ConfigError, needed_for=path)
    return path


def check_html_robot(robot: Robot) -> Robot:
    """`robot` if it has visual geometry to draw, else `RobotLoadError` (cheap enough to call
    before a run, so that ``oft run --html`` fails before it simulates)."""
    visual_models(robot)
    return robot


def export_html(result: SimResult | list[SimResult], path: Path, robot=None,
                options: AnimationOptions = AnimationOptions(),
                labels: list[str] | None = None) -> SceneSummary:
    """Write the animation of `result` (one run, or several on one clock: see `scene_html`)
    to one offline HTML file at `path` (atomically).

    Only a new file or an earlier oft_control HTML file is written (`check_html_target`);
    a write error (disk full, …) raises `ConfigError` naming `path`, leaving no partial file.
    """
    from ...results import atomic

    path = check_html_target(path)
    html, summary = scene_html(result, robot, options, labels)
    check_html_target(path)          # again: the file may have appeared while the scene drew
    from ...results.stamp import stamp

    atomic.write_file(path, stamp(html.encode("utf-8")), ConfigError)
    log.info("wrote %s (%.0f kB, %d run(s), %d frames at %.1f frames/s)", path,
             path.stat().st_size / 1e3, len(summary.runs), summary.n_frames, summary.fps)
    return summary
