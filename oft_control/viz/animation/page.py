"""oft's viewer page (``template.html``): meshcat's viewer plus the camera's orbit target, the
legend, the labels over each run and the live status line; offline or connected live.

Cheap to import (no numpy, no meshcat): the live server's child process serves it.
"""

from __future__ import annotations

from pathlib import Path

_HTML_TEMPLATE = (Path(__file__).resolve().parent / "template.html").read_text(encoding="utf-8")
"""The page: ``{{MAIN_JS}}`` (meshcat's viewer script) and ``{{BOOT}}`` (how the commands
arrive: replayed from the file, or over the websocket) are filled in."""


def page(viewer_script: str, boot: str) -> str:
    """The page with `viewer_script` (a ``<script>`` element) and the `boot` statement."""
    return _HTML_TEMPLATE.replace("{{BOOT}}", boot).replace("{{MAIN_JS}}", viewer_script)


def live_page() -> str:
    """The page the live server sends for ``/static/``: meshcat's script from the server,
    the scene over the websocket."""
    return page('<script src="main.min.js"></script>', "viewer.connect();")
