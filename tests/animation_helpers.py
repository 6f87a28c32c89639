"""Helpers of the animation tests: headless Chromium, colour masks, forward kinematics and
synthetic results (shared by tests/viz/test_animation*.py).

Browser tests need Debian ``chromium`` (``make test`` installs it). Without it they are skipped,
except under CI (``CI=true``), where a missing browser is a failure.
"""

from __future__ import annotations

import base64
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from oft_control.model.robot import Robot
from oft_control.results.sim_result import SimResult

WIDTH, HEIGHT = 1280, 800
# URDF colours of the two-link arm's moving bodies, as hues in degrees.
LINK_HUES = {"link1 (blue)": 220.0, "link2 (orange)": 33.0, "tip (red)": 0.0}


def chromium() -> str:
    """Path of the Chromium binary, or skip (fail under CI) when there is none."""
    for path in (os.environ.get("OFT_CHROMIUM"), shutil.which("chromium"), "/usr/bin/chromium"):
        if path and os.path.isfile(path) and os.access(path, os.X_OK):
            return path
    reason = ("Chromium not found (install the Debian packages chromium and chromium-driver; "
              "`make test` does that as root)")
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(reason + " — under CI the browser tests must run")
    pytest.skip(reason)


LEGEND_BOX = (240, 120)
"""Width and height, px, of the bottom-left corner that holds the page's legend."""


def screenshot(url: str, out: Path, tmp: Path, blank_legend: bool = True) -> np.ndarray:
    """Render `url` in headless Chromium (the recipe of issue 4) and return RGB pixels."""
    from PIL import Image

    profile = tmp / f"profile-{out.stem}"
    cmd = [chromium(), "--headless=new", "--no-sandbox", "--disable-gpu",
           "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           "--no-first-run", "--disable-quic", f"--user-data-dir={profile}",
           "--virtual-time-budget=10000", f"--window-size={WIDTH},{HEIGHT}",
           f"--screenshot={out}", url]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert out.is_file(), f"Chromium wrote no screenshot (exit {proc.returncode}): {proc.stderr[-2000:]}"
    img = np.asarray(Image.open(out).convert("RGB"), dtype=float) / 255.0
    if blank_legend:      # the legend's swatches repeat the scene's colours: not the scene
        img = img.copy()
        img[-LEGEND_BOX[1]:, :LEGEND_BOX[0]] = 1.0
    return img


def hue_mask(img: np.ndarray, hue_deg: float, tol: float = 14.0) -> np.ndarray:
    """Pixels whose hue is within `tol` degrees of `hue_deg` and that are clearly coloured."""
    mx, mn = img.max(axis=2), img.min(axis=2)
    chroma = mx - mn
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    safe = np.where(chroma > 0, chroma, 1.0)
    h = np.where(mx == r, ((g - b) / safe) % 6, np.where(mx == g, (b - r) / safe + 2,
                                                         (r - g) / safe + 4)) * 60.0
    dist = np.abs((h - hue_deg + 180.0) % 360.0 - 180.0)
    sat = np.where(mx > 0, chroma / np.where(mx > 0, mx, 1.0), 0.0)
    return (dist < tol) & (sat > 0.45) & (mx > 0.25)


def fk_point(robot: Robot, q: np.ndarray, frame: str, offset=(0.0, 0.0, 0.0)) -> np.ndarray:
    """World position of `offset` (m, in `frame`) at configuration q — independent of the scene."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return data.oMf[robot.model.getFrameId(frame)].act(np.asarray(offset, float))


def decode_commands(html: str) -> list[dict]:
    """The meshcat commands embedded in an exported page, decoded."""
    import umsgpack

    block = html.split("var commands = [", 1)[1].split("];", 1)[0]
    return [umsgpack.unpackb(base64.b64decode(s)) for s in re.findall(r'"([A-Za-z0-9+/=]+)"', block)]


def erd_robot(name: str) -> Robot:
    """An example-robot-data arm as a `Robot` with its URDF and package folder (for meshes)."""
    import example_robot_data as erd

    wrapper = erd.load(name)
    urdf = Path(wrapper.urdf).resolve()
    share = next(p for p in urdf.parents if (p / "example-robot-data").is_dir())
    return Robot(wrapper.model, name, urdf, (share,))


def synthetic_result(robot: Robot, duration: float = 4.0, dt: float = 0.01) -> SimResult:
    """A SimResult moving every joint sinusoidally (desired motion leads by 0.3 s)."""
    t = np.arange(0.0, duration + dt / 2, dt)
    n = robot.nq
    amp = np.linspace(0.8, 0.3, n)
    phase = np.sin(2 * np.pi * 0.25 * t)[:, None]
    lead = np.sin(2 * np.pi * 0.25 * (t + 0.3))[:, None]
    q0 = pin.neutral(robot.model)
    z = np.zeros((t.size, n))
    return SimResult(t=t, q=q0 + amp * phase, v=z, q_desired=q0 + amp * lead, qd_desired=z,
                     tau_cmd=z, tau_applied=z, theta_hat=np.zeros((t.size, 0)), filter_output=z,
                     controller_state=z, theta_true=np.zeros(0), torque_limit=np.ones(n),
                     joint_names=robot.joint_names,
                     config={"robot": {"name": robot.name, "urdf": str(robot.urdf_path)}})


