"""Tests of oft_control.viz.animation: decimation, scene content against forward kinematics, the
offline HTML rendered in real headless Chromium, the loopback live server and its lifetime.

Browser tests need Debian ``chromium`` (``make test`` installs it). Without it they are skipped,
except under CI (``CI=true``), where a missing browser is a failure.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from oft_control.viz import animation
from oft_control.viz.animation import AnimationOptions, frame_indices, scene_html
from oft_control.errors import ConfigError, ResultError
from oft_control.results.storage import load_result, save_result
from oft_control.model.robot import Robot
from oft_control.model.catalog import load_robot
from oft_control.experiments.run_spec import RunSpec, run

from animation_helpers import (HEIGHT, LINK_HUES, WIDTH, chromium, decode_commands, erd_robot,
                               fk_point, hue_mask, screenshot, synthetic_result)

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def two_link_dir(tmp_path_factory) -> Path:
    """A real 4 s two-link run (paper trajectory T1), saved as a results folder."""
    folder = tmp_path_factory.mktemp("anim") / "two_link"
    save_result(run(RunSpec(duration=4.0)), folder)
    return folder


@pytest.fixture(scope="module")
def two_link_robot() -> Robot:
    return load_robot("two_link")


def test_missing_chromium_skips_locally_but_fails_under_ci(monkeypatch, tmp_path):
    """The browser tests may only be skipped outside CI (`make test` installs Chromium)."""
    monkeypatch.setenv("OFT_CHROMIUM", str(tmp_path / "no-such-chromium"))
    monkeypatch.setattr(shutil, "which", lambda name: None)
    real_isfile = os.path.isfile
    monkeypatch.setattr(os.path, "isfile", lambda p: False if "chromium" in str(p) else real_isfile(p))
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception, match="Chromium not found"):
        chromium()
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="under CI"):
        chromium()


# --- decimation and scene content (no browser) -------------------------------------------------

def test_frame_indices_decimate_a_20s_run_to_30_frames_per_second():
    """20 s on a 1 ms grid → 601 frames, each the sample nearest k/30 s (error ≤ 0.5 ms)."""
    t = np.arange(20001) * 1e-3
    idx, fps = frame_indices(t, 30.0)
    assert fps == 30.0 and idx.size == 601
    assert np.max(np.abs(t[idx] - np.arange(601) / 30.0)) <= 0.5e-3 + 1e-12
    assert idx[-1] == t.size - 1


def test_frame_indices_lower_the_rate_to_bound_long_runs():
    """A 600 s run at 30 frames/s would need 18001 frames; max_frames = 1800 caps it."""
    t = np.arange(60001) * 1e-2
    idx, fps = frame_indices(t, 30.0, max_frames=1800)
    assert idx.size <= 1801 and fps == pytest.approx(1799 / 600.0)


def test_options_reject_bad_frame_rate():
    with pytest.raises(ConfigError, match="between 1 and 60"):
        AnimationOptions(fps=120).validated()


def test_scene_keyframes_match_forward_kinematics(two_link_dir, two_link_robot):
    """The tip sphere's keyframe k sits at FK(q(t_k)) (arm) and FK(q_d(t_k)) (ghost), ≤ 1e-5 m.

    Also: the HTML loads no external resource, the animation plays on load, and its clips run
    at 30 frames/s over the 4 s run (121 frames).
    """
    result = load_result(two_link_dir)
    html, summary = scene_html(result)
    assert "<script src" not in html and "http://" not in html.split("var commands", 1)[1]
    cmds = decode_commands(html)
    anims = [c for c in cmds if c["type"] == "set_animation"]
    assert len(anims) == 1 and anims[0]["options"]["play"] is True
    clips = {a["path"]: a["clip"] for a in anims[0]["animations"]}
    idx, _ = frame_indices(result.t, 30.0)
    assert summary.n_frames == idx.size == 121
    for layer, qs in (("arm", result.q), ("ghost", result.q_desired)):
        clip = clips[f"/meshcat/oft/run0/{layer}/tip_0"]
        assert clip["fps"] == 30.0
        pos = next(tr for tr in clip["tracks"] if tr["name"] == ".position")
        assert len(pos["keys"]) == 121
        for key in pos["keys"][::10]:
            k = key["time"]
            expected = fk_point(two_link_robot, qs[idx[k]], "tip")
            np.testing.assert_allclose(key["value"], expected, atol=1e-5)
    # The base never moves: it gets a fixed transform and no animation track.
    assert "/meshcat/oft/run0/arm/base_link_0" not in clips


def test_camera_sees_the_whole_motion(two_link_dir, two_link_robot):
    """Every joint origin and tip position of the run projects inside a 1280×800 view."""
    result = load_result(two_link_dir)
    _, summary = scene_html(result)
    data = two_link_robot.model.createData()
    for q in result.q[::50]:
        pin.forwardKinematics(two_link_robot.model, data, q)
        for point in [m.translation for m in data.oMi] + [fk_point(two_link_robot, q, "tip")]:
            x, y = summary.camera.project(point, WIDTH, HEIGHT)
            assert 0 <= x <= WIDTH and 0 <= y <= HEIGHT, (point, x, y)


def test_result_robot_mismatch_is_a_clear_error(two_link_dir):
    result = load_result(two_link_dir)
    with pytest.raises(ResultError, match="nq = 6"):
        animation.resolve_robot(result, erd_robot("ur5"))


# --- CLI errors --------------------------------------------------------------------------------

def oft(*args, **kwargs) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "oft_control.cli", *map(str, args)],
                          capture_output=True, text=True, env=env, timeout=120, **kwargs)


@pytest.mark.parametrize("kind", ["missing", "not_a_result", "corrupt"])
def test_animate_bad_result_folder_fails_clearly(tmp_path, two_link_dir, kind):
    """Missing, foreign or corrupt folders: exit 2, one line naming the folder, no traceback."""
    folder = tmp_path / kind
    if kind == "not_a_result":
        folder.mkdir()
        (folder / "notes.txt").write_text("hello")
    elif kind == "corrupt":
        shutil.copytree(two_link_dir, folder)
        (folder / "result.npz").write_bytes(b"not a zip file")
    proc = oft("animate", folder, "--html", tmp_path / "out.html")
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("oft animate: error:") and str(folder) in proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "out.html").exists()


def test_run_html_writes_the_animation(tmp_path):
    """`oft run --html FILE` writes a bounded HTML file (2 s run: 61 frames, < 2 MB)."""
    out = tmp_path / "run.html"
    proc = oft("run", "--duration", "2", "--no-plots", "--out", tmp_path / "res", "--html", out)
    assert proc.returncode == 0, proc.stderr
    assert out.is_file() and out.stat().st_size < 2e6
    assert "61 frames at 30 frames/s" in proc.stdout


# --- offline HTML in a real browser ---------------------------------------------------------------

def test_exported_html_renders_the_moving_arm_in_chromium(tmp_path, two_link_dir, two_link_robot):
    """Screenshots at t = 1 s and 2.25 s of the exported file (opened as FILE.html#t=…).

    Checks: each moving link's URDF colour is on screen; the red tip's centroid is within 12 px
    of the tip projected from forward kinematics through the scene's camera; the frames differ
    around both tip positions (the arm moved) but not at the static base.
    """
    chromium()
    result = load_result(two_link_dir)
    html_file = tmp_path / "two_link.html"
    summary = animation.export_html(result, html_file)
    times = (1.0, 2.25)
    tips = []
    for t in times:
        k = int(np.argmin(np.abs(result.t - t)))
        tips.append(fk_point(two_link_robot, result.q[k], "tip"))
    assert np.linalg.norm(tips[0] - tips[1]) > 0.2, "precondition: the tip moves > 0.2 m"

    shots = []
    for t, tip in zip(times, tips):
        img = screenshot(f"{html_file.as_uri()}#t={t}", tmp_path / f"t{t}.png", tmp_path)
        shots.append(img)
        for name, hue in LINK_HUES.items():
            assert hue_mask(img, hue).sum() >= 80, f"{name} not visible at t = {t} s"
        ys, xs = np.nonzero(hue_mask(img, LINK_HUES["tip (red)"]))
        px, py = summary.camera.project(tip, WIDTH, HEIGHT)
        assert np.hypot(xs.mean() - px, ys.mean() - py) < 12, (t, xs.mean(), ys.mean(), px, py)

    diff = np.abs(shots[0] - shots[1]).max(axis=2) > 0.15
    assert diff.mean() > 0.002, "the two frames are (almost) identical"
    for tip in tips:
        x, y = (int(round(v)) for v in summary.camera.project(tip, WIDTH, HEIGHT))
        assert diff[y - 8:y + 9, x - 8:x + 9].any(), "no change where the tip was"
    base = summary.camera.project(np.array([0.0, 0.0, -0.1]), WIDTH, HEIGHT)
    bx, by = (int(round(v)) for v in base)
    assert not diff[by - 4:by + 5, bx - 4:bx + 5].any(), "the static base changed"


def test_ur5_meshes_render_and_file_stays_bounded(tmp_path):
    """A UR5 (DAE meshes via Pinocchio) animates: 4 s → 121 frames, file < 5 MB, arm on screen
    at two times and the frames differ."""
    chromium()
    robot = erd_robot("ur5")
    result = synthetic_result(robot, duration=4.0)
    html_file = tmp_path / "ur5.html"
    summary = animation.export_html(result, html_file, robot=robot)
    assert summary.tip_frame == "tool0" and summary.n_frames == 121
    assert html_file.stat().st_size < 5e6
    shots = [screenshot(f"{html_file.as_uri()}#t={t}", tmp_path / f"ur5_{t}.png", tmp_path)
             for t in (0.0, 1.0)]
    for img in shots:
        assert (img.min(axis=2) < 0.85).mean() > 0.01, "no arm drawn (almost all background)"
    assert (np.abs(shots[0] - shots[1]).max(axis=2) > 0.15).mean() > 0.002


# --- live server -------------------------------------------------------------------------------

def _listening(port: int) -> list[str]:
    """Local addresses listening on TCP `port` (from /proc/net/tcp{,6})."""
    found = []
    for name in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not os.path.exists(name):
            continue
        for line in Path(name).read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            addr, p = local.split(":")
            if state == "0A" and int(p, 16) == port:
                found.append(socket.inet_ntoa(bytes.fromhex(addr)[::-1]) if len(addr) == 8 else addr)
    return found


def _children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(x) for x in text.split()]


def _start_live(folder: Path, *extra) -> tuple[subprocess.Popen, str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-m", "oft_control.cli", "animate", str(folder),
                             "--serve-for", "120", *map(str, extra)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 60
    for line in proc.stdout:
        if line.startswith("http://"):
            return proc, line.strip()
        if time.monotonic() > deadline:
            break
    proc.kill()
    raise AssertionError(f"no URL printed: {proc.stderr.read()}")


def _gone(pid: int, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
            with open(f"/proc/{pid}/stat") as fh:
                if fh.read().split(")")[-1].split()[0] == "Z":
                    return True
        except (ProcessLookupError, FileNotFoundError):
            return True
        time.sleep(0.1)
    return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="uses /proc")
def test_live_server_is_loopback_only_renders_and_stops_on_ctrl_c(tmp_path, two_link_dir):
    """`oft animate DIR`: web and ZMQ ports listen on 127.0.0.1 only, a browser gets the arm,
    and SIGINT (Ctrl-C) ends the command with exit 0 and no server process left."""
    proc, url = _start_live(two_link_dir)
    try:
        servers = _children(proc.pid)
        assert len(servers) == 1
        port = int(re.search(r":(\d+)/", url).group(1))
        assert _listening(port) == ["127.0.0.1"], _listening(port)
        if shutil.which("chromium") or os.path.exists("/usr/bin/chromium") or \
                os.environ.get("CI", "").lower() == "true":
            img = screenshot(url, tmp_path / "live.png", tmp_path)
            for name, hue in LINK_HUES.items():
                assert hue_mask(img, hue).sum() >= 80, f"{name} not visible in the live view"
        proc.send_signal(signal.SIGINT)
        assert proc.wait(20) == 0
        assert _gone(servers[0]), "the meshcat server outlived `oft animate`"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="uses /proc")
def test_live_server_dies_with_a_killed_parent(two_link_dir):
    """SIGKILL leaves no chance for cleanup code: the server must notice and exit by itself."""
    proc, _ = _start_live(two_link_dir)
    servers = _children(proc.pid)
    assert len(servers) == 1
    proc.kill()
    proc.wait()
    assert _gone(servers[0]), "the meshcat server outlived its killed parent"


def test_live_port_in_use_is_a_clear_error(two_link_dir):
    """--port P with P taken: exit 2 naming the port, no server left behind."""
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        proc = oft("animate", two_link_dir, "--port", port, "--serve-for", "5")
    assert proc.returncode == 2
    assert f"port {port} on 127.0.0.1 is in use" in proc.stderr


def test_meshcat_is_imported_only_when_animating():
    """The core, the CLI and even `oft_control.viz.animation` itself import meshcat lazily."""
    code = ("import sys, oft_control, oft_control.cli, oft_control.viz.animation; "
            "assert 'meshcat' not in sys.modules, 'meshcat imported eagerly'")
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr


def test_recorded_user_urdf_is_drawn_not_the_bundled_namesake(tmp_path):
    """A result of a user's x/two_link.urdf (l1 = 1.6 m) is drawn with that file, not the bundled arm."""
    from oft_control.viz.animation import resolve_robot
    from oft_control.model.catalog import URDF_DIR
    from oft_control.experiments.run_spec import RunSpec, run

    (tmp_path / "x").mkdir()
    user = tmp_path / "x" / "two_link.urdf"
    user.write_text((URDF_DIR / "two_link.urdf").read_text().replace(
        '<origin xyz="1 0 0" rpy="0 0 0"/>\n    <axis', '<origin xyz="1.6 0 0" rpy="0 0 0"/>\n    <axis'))
    result = run(RunSpec(robot=str(user), duration=0.2, torque_limit=(400.0, 100.0)))
    drawn = resolve_robot(result)
    assert drawn.urdf_path == user.resolve()
    assert drawn.model.jointPlacements[2].translation[0] == pytest.approx(1.6)
