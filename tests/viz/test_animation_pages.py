"""What a reader sees on an animation page: the arm on its floor, links and ghost told apart,
several runs on one page, a live run drawn while it computes (headless Chromium), and the
scene facts behind them checked against forward kinematics."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from animation_helpers import (HEIGHT, LINK_HUES, WIDTH, chromium, decode_commands, fk_point,
                               hue_mask, screenshot, synthetic_result)
from oft_control.errors import ConfigError, ResultError
from oft_control.experiments.run_spec import RunSpec, build_run, run, simulate_built
from oft_control.model.catalog import load_robot
from oft_control.results.storage import load_result, save_result
from oft_control.viz import animation
from oft_control.viz.animation import AnimationOptions, scene_html
from oft_control.viz.animation.options import FLOOR_RGB, GHOST_RGBA, LINK_PALETTE

ROOT = Path(__file__).resolve().parents[2]


def hue_of(rgb) -> float:
    """Hue of an RGB colour, degrees (a translucent colour over white or the light floor
    keeps its hue: blending with grey adds the same to every channel)."""
    r, g, b = rgb[:3]
    mx, mn = max(r, g, b), min(r, g, b)
    c = mx - mn
    h = ((g - b) / c) % 6 if mx == r else ((b - r) / c + 2 if mx == g else (r - g) / c + 4)
    return 60.0 * h


GHOST_HUE = hue_of(GHOST_RGBA)          # 188°


def floor_mask(img: np.ndarray) -> np.ndarray:
    """Pixels of the floor's plane colour (the grid lines are darker and not counted)."""
    return (np.abs(img - np.asarray(FLOOR_RGB)) < 0.035).all(axis=2)


def arm_mask(img: np.ndarray) -> np.ndarray:
    """Clearly coloured pixels that are not the ghost's cyan (links, tip, tip paths)."""
    mx, mn = img.max(axis=2), img.min(axis=2)
    sat = (mx - mn) / np.where(mx > 0, mx, 1.0)
    return (sat > 0.45) & (mx > 0.25) & ~hue_mask(img, GHOST_HUE, tol=20.0)


@pytest.fixture(scope="module")
def pages(tmp_path_factory):
    """First frames (t = 0) of the two-link arm (a real run), the UR5 and the Panda."""
    chromium()
    tmp = tmp_path_factory.mktemp("pages")
    out = {}
    for name in ("two_link", "ur5", "panda"):
        robot = load_robot(name)
        result = (run(RunSpec(duration=2.0, q0_offset=(0.3, -0.3))) if name == "two_link"
                  else synthetic_result(robot, duration=2.0))
        html = tmp / f"{name}.html"
        summary = animation.export_html(result, html, robot=robot)
        img = screenshot(f"{html.as_uri()}#t=0", tmp / f"{name}.png", tmp)
        out[name] = (robot, result, summary, img)
    return out


# --- the floor and the camera (no browser) -------------------------------------------------

def test_floor_lies_under_every_body_and_the_camera_aims_at_the_motion():
    """Two-link run: the floor is at the lowest point any body reaches (the base box's bottom,
    z = −0.2 m, or lower), every sampled surface point of the arm is above it; the camera's
    orbit target is the middle of the motion and the scene itself is not shifted."""
    robot = load_robot("two_link")
    result = run(RunSpec(duration=2.0, q0_offset=(0.3, -0.3)))
    html, summary = scene_html(result)
    lowest = -0.2
    for q in result.q[::50]:     # the links are cylinders of radius ≤ 0.05 m, the tip 0.06 m
        for frame, radius in (("joint2", 0.05), ("tip", 0.06)):
            lowest = min(lowest, fk_point(robot, q, frame)[2] - radius)
    assert summary.floor_z <= lowest + 1e-9
    assert summary.floor_z >= lowest - 0.1, "the floor is far below the arm"
    cmds = decode_commands(html)
    target = [c for c in cmds if c["type"] == "set_property" and c["property"] == "oft_target"]
    np.testing.assert_allclose(target[-1]["value"], summary.camera.target, atol=1e-5)
    pts = [fk_point(robot, q, f) for q in np.vstack([result.q, result.q_desired])[::20]
           for f in ("joint1", "joint2", "tip")] + [[-0.1, -0.1, -0.2], [0.1, 0.1, 0.0]]
    lo, hi = np.min(pts, axis=0), np.max(pts, axis=0)
    assert np.all(summary.camera.target >= lo - 0.1) and np.all(summary.camera.target <= hi + 0.1)
    np.testing.assert_allclose(summary.camera.target, (lo + hi) / 2, atol=0.1)
    shifts = [c for c in cmds if c["type"] == "set_transform" and c["path"] == "/meshcat"]
    assert all(np.allclose(c["matrix"], np.eye(4).ravel()) for c in shifts)


@pytest.mark.parametrize("name", ["two_link", "ur5"])
def test_both_grid_directions_are_seen_across(name):
    """A floor cell's x and y edges both project to ≥ 15 px at 1280 × 800 and are not
    parallel on screen (> 20° apart): both families of grid lines show."""
    robot = load_robot(name)
    result = (run(RunSpec(duration=1.0)) if name == "two_link"
              else synthetic_result(robot, duration=1.0))
    _, s = scene_html(result, robot=robot)
    c = np.array([s.camera.target[0], s.camera.target[1], s.floor_z])
    p0 = np.array(s.camera.project(c, WIDTH, HEIGHT))
    ex = np.array(s.camera.project(c + [s.grid_spacing, 0, 0], WIDTH, HEIGHT)) - p0
    ey = np.array(s.camera.project(c + [0, s.grid_spacing, 0], WIDTH, HEIGHT)) - p0
    assert np.linalg.norm(ex) >= 15 and np.linalg.norm(ey) >= 15, (ex, ey)
    angle = np.degrees(np.arccos(abs(ex @ ey) / np.linalg.norm(ex) / np.linalg.norm(ey)))
    assert angle > 20, angle


def test_runs_that_cannot_share_a_clock_are_refused():
    """A 2 s and a 1 s run: ResultError naming both durations."""
    long_run, short_run = run(RunSpec(duration=2.0)), run(RunSpec(duration=1.0))
    with pytest.raises(ResultError, match=r"cannot share one clock.*A: 2 s, B: 1 s"):
        scene_html([long_run, short_run], labels=["A", "B"])


def test_options_reject_an_unknown_layout():
    with pytest.raises(ConfigError, match="layout 'grid'.*'side', 'overlay'"):
        AnimationOptions(layout="grid").validated()


def test_many_runs_share_the_frame_budget():
    """4 runs of 20 s at 30 frames/s would need 4 × 601 frames; max_frames = 1800 in all
    gives each 450 frames (22.45 frames/s)."""
    from oft_control.viz.animation.tracks import page_frames

    t = np.arange(20001) * 1e-3
    results = [synthetic_result(load_robot("two_link"), duration=20.0, dt=1e-3)] * 4
    times, fps, idx = page_frames(results, 20.0, 30.0, 1800)
    assert len(times) * 4 <= 1800 and fps == pytest.approx(449 / 20.0)
    assert np.max(np.abs(t[idx[0]] - times)) <= 0.5e-3 + 1e-12


def test_tip_paths_are_tubes_and_the_desired_one_is_dashed_on_top():
    """A 1 m straight path: every tube vertex is width/2 = 5 mm from the path's axis; the
    dashed tube (dash 0.1 m) covers about half of the length and is drawn without a depth
    test (on top of the solid path)."""
    from oft_control.viz.animation.geometry import _tube

    pts = np.column_stack([np.linspace(0, 1, 101), np.full(101, 0.05), np.full(101, 0.05)])
    solid, dashed = _tube(pts, (0.5, 0.1, 0.7), 0.01), _tube(pts, (0.1, 0.6, 0.2), 0.01, dash=0.1)
    v = solid.geometry.vertices
    np.testing.assert_allclose(np.hypot(v[:, 1] - 0.05, v[:, 2] - 0.05), 0.005, atol=1e-6)
    low = dashed.lower()
    material = low["materials"][0]
    assert material["depthTest"] is False and material["transparent"] is True
    xs = dashed.geometry.vertices[:, 0]
    covered = sum(1 for k in range(100) if ((xs >= k / 100 - 1e-9) & (xs <= (k + 1) / 100 + 1e-9)).sum() >= 12)
    assert 40 <= covered <= 60, covered


# --- what a reader sees (headless Chromium) ---------------------------------------------------

@pytest.mark.parametrize("name", ["two_link", "ur5", "panda"])
def test_arm_stands_above_its_floor_and_fills_half_the_frame(pages, name):
    """First frame: the floor covers ≥ 10 % of the picture; straight down the picture from
    the arm's lowest coloured pixel, past the robot's own (grey) base, comes the floor, not
    the empty white page; the floor reaches further down than the arm (it is under the arm,
    not across it); the motion (arm and paths) spans at least half the frame's height or
    width."""
    _, _, _, img = pages[name]
    floor, arm = floor_mask(img), arm_mask(img)
    assert floor.mean() > 0.10, f"floor covers {floor.mean():.1%}"
    ys, xs = np.nonzero(arm)
    assert ys.size > 500, "no arm on screen"
    bottom = ys.max()
    x_bottom = int(np.median(xs[ys >= bottom - 2]))
    column = img[bottom + 1:, x_bottom]
    white = (column > 0.97).all(axis=1)
    on_floor = floor[bottom + 1:, x_bottom]
    first = np.flatnonzero(white | on_floor)
    assert first.size and on_floor[first[0]], \
        f"empty page, not floor, under the arm's lowest pixel ({x_bottom}, {bottom})"
    assert np.nonzero(floor)[0].max() > bottom
    assert (ys.max() - ys.min()) >= HEIGHT / 2 or (xs.max() - xs.min()) >= WIDTH / 2


def test_ur5_links_show_three_distinct_hues_and_the_ghost_another(pages):
    """The UR5's URDF has no materials: ≥ 3 palette hues (≥ 150 px each) are on screen, and
    the ghost's cyan is ≥ 30° from every one of them."""
    _, _, _, img = pages["ur5"]
    hues = [hue_of(c) for c in LINK_PALETTE]
    seen = [h for h in hues if hue_mask(img, h, tol=8.0).sum() >= 150]
    assert len(set(round(h) for h in seen)) >= 3, seen
    assert min(abs((h - GHOST_HUE + 180) % 360 - 180) for h in hues) >= 30


def test_ghost_is_told_apart_from_the_arm(pages):
    """Two-link arm started 0.3 rad off: the ghost's cyan is on screen (≥ 300 px) near the
    desired elbow projected through the camera, and the link colours near the actual one."""
    robot, result, summary, img = pages["two_link"]
    ghost = hue_mask(img, GHOST_HUE, tol=15.0)
    assert ghost.sum() >= 300
    k = 0
    for q, mask in ((result.q_desired[k], ghost), (result.q[k], hue_mask(img, LINK_HUES[
            "link2 (orange)"]) | hue_mask(img, LINK_HUES["link1 (blue)"]))):
        x, y = (int(round(v)) for v in summary.camera.project(fk_point(robot, q, "joint2"),
                                                              WIDTH, HEIGHT))
        assert mask[max(0, y - 25):y + 26, max(0, x - 25):x + 26].sum() > 30, (x, y)


def test_two_run_page_shows_both_arms(tmp_path):
    """`oft animate A B --html`: both runs' red tips are drawn where their lanes put them
    (red centroid within 15 px of each tip projected through the camera), with labels."""
    chromium()
    robot = load_robot("two_link")
    folders = []
    for name, controller in (("a", "adaptive_oft"), ("b", "pd_fd")):
        folders.append(tmp_path / name)
        save_result(run(RunSpec(duration=2.0, controller=controller, q0_offset=(0.3, -0.3))),
                    folders[-1])
    html = tmp_path / "two.html"
    proc = subprocess.run([sys.executable, "-m", "oft_control.cli", "animate", *map(str, folders),
                           "--html", str(html)], capture_output=True, text=True, timeout=120,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert proc.returncode == 0, proc.stderr
    assert "2 runs" in proc.stdout
    _, summary = scene_html([load_result(f) for f in folders])
    assert [r.label for r in summary.runs] == ["adaptive_oft", "pd_fd"]
    img = screenshot(f"{html.as_uri()}#t=0", tmp_path / "two.png", tmp_path)
    red = hue_mask(img, LINK_HUES["tip (red)"])
    for r in summary.runs:
        x, y = summary.camera.project(r.tip_path[0], WIDTH, HEIGHT)
        near = red[int(y) - 30:int(y) + 31, int(x) - 30:int(x) + 31]
        assert near.sum() >= 40, f"no tip of {r.label} near ({x:.0f}, {y:.0f})"
        ys, xs = np.nonzero(near)
        assert np.hypot(xs.mean() - 30, ys.mean() - 30) < 15
    legend = [c for c in decode_commands(html.read_text()) if c["type"] == "set_property"
              and c["property"] == "oft_legend"]
    assert [lab["text"] for lab in json.loads(legend[-1]["value"])["labels"]] == \
        ["adaptive_oft", "pd_fd"]


def test_runs_of_one_robot_carry_its_meshes_once():
    """A 3-run UR5 page: runs 2 and 3 copy run 1's objects node for node (``oft_clone``, no
    meshes of their own), so the page is < 1.3 × the 1-run page (the meshes are most of it)."""
    robot = load_robot("ur5")
    result = synthetic_result(robot, duration=1.0)
    one, _ = scene_html(result, robot=robot)
    three, summary = scene_html([result] * 3, robot=robot, labels=["a", "b", "c"])
    clones = [c for c in decode_commands(three) if c["type"] == "set_property"
              and c["property"] == "oft_clone"]
    sources = {json.loads(c["value"])["of"] for c in clones}
    targets = {c["path"] for c in clones}
    assert targets == {f"/meshcat/{n}" for r in summary.runs[1:]
                       for n in r.arm_nodes + r.ghost_nodes}
    assert sources == {f"/meshcat/{n}" for n in summary.runs[0].arm_nodes +
                       summary.runs[0].ghost_nodes}
    assert len(clones) == 2 * len(sources)
    meshes = [c for c in decode_commands(three) if c["type"] == "set_object"
              and "/run1/" in c["path"] and "/paths/" not in c["path"]]
    assert meshes == []
    assert len(three) < 1.3 * len(one), (len(three), len(one))


def test_overlay_colours_each_run_and_shares_one_ghost():
    """Two runs of one robot and one desired trajectory overlaid: run 2's moving links are
    copies in RUN_PALETTE[1] (run 1's in RUN_PALETTE[0]), one ghost (run 1's) and one desired
    path; the legend names both runs with their colours."""
    from oft_control.viz.animation.options import RUN_PALETTE

    robot = load_robot("two_link")
    a, b = synthetic_result(robot, duration=1.0), synthetic_result(robot, duration=1.0)
    b.q[:] = b.q * 0.5
    html, summary = scene_html([a, b], robot=robot, labels=["A", "B"],
                               options=AnimationOptions(layout="overlay"))
    assert summary.layout == "overlay" and summary.runs[1].ghost_nodes == []
    np.testing.assert_allclose(summary.runs[1].offset, 0.0)
    cmds = decode_commands(html)
    clones = {c["path"]: json.loads(c["value"]) for c in cmds
              if c["type"] == "set_property" and c["property"] == "oft_clone"}
    link2 = clones["/meshcat/oft/run1/arm/link2_0"]
    assert link2["of"] == "/meshcat/oft/run0/arm/link2_0"
    np.testing.assert_allclose(link2["colour"][:3], RUN_PALETTE[1])
    assert "/meshcat/oft/run1/arm/base_link_0" not in clones            # one base
    drawn = [c["path"] for c in cmds if c["type"] == "set_object"]
    assert "/meshcat/oft/run1/paths/tip_desired" not in drawn
    assert "/meshcat/oft/run1/paths/tip" in drawn
    items = [i["text"] for i in summary.legend["items"]]
    assert items[:2] == ["A: arm and tip path", "B: arm and tip path"]


def test_a_run_that_stopped_early_is_shown_frozen_and_labelled():
    """A 2 s run that diverged at t = 1 s (NaN afterwards) next to a finished one: the page
    has 61 frames; the stopped run's frames after 1 s repeat its last finite pose, and its
    label says when it stopped."""
    robot = load_robot("two_link")
    ok, bad = synthetic_result(robot, duration=2.0), synthetic_result(robot, duration=2.0)
    bad.q[101:] = np.nan
    bad.status = "diverged"
    for r in (ok, bad):
        r.config["simulation"] = {"duration": 2.0}
    _, summary = scene_html([ok, bad], robot=robot, labels=["ok", "bad"])
    assert summary.n_frames == 61
    stopped = summary.runs[1]
    assert stopped.stopped_early and stopped.end_s == pytest.approx(1.0)
    assert np.abs(stopped.tip_path[30:] - stopped.tip_path[30]).max() <= 1e-12
    assert "bad (stopped at t = 1.00 s)" in [lab["text"] for lab in summary.legend["labels"]]


def test_experiment_runs_are_chosen_by_index_or_label(tmp_path):
    """`--runs 0,pd`: the runs 00000-oft and 00001-pd of an experiment folder, in order."""
    from oft_control.cli.animate import result_folders

    runs = tmp_path / "exp" / "runs"
    for name in ("00000-oft", "00001-pd", "00002-lf"):
        (runs / name).mkdir(parents=True)
        (runs / name / "result.npz").write_bytes(b"")
    chosen = result_folders([tmp_path / "exp"], "0,pd")
    assert [p.name for p, _ in chosen] == ["00000-oft", "00001-pd"]
    with pytest.raises(ConfigError, match="--runs '9'.*00000-oft"):
        result_folders([tmp_path / "exp"], "9")


# --- live while it computes --------------------------------------------------------------------

def test_live_page_changes_while_the_run_is_still_computing(tmp_path):
    """A 3 s two-link run streamed with `LiveRun`: the run is held inside its loop at t = 0.5 s
    and t = 1.5 s (it is still computing) while Chromium loads the live page; the red tip is
    where forward kinematics puts q(t) each time (≤ 15 px) and the two pictures differ there.
    After the run the finished animation is served."""
    chromium()
    from oft_control.viz.animation.live import LiveRun

    built = build_run(RunSpec(duration=3.0))
    q0 = built.trajectory.evaluate(0.0).q.reshape(-1)
    live = LiveRun(built.robot, built.trajectory, q0, 3.0)
    holds = {0.5: threading.Event(), 1.5: threading.Event()}
    reached = {t: threading.Event() for t in holds}
    seen = {}

    def observer(t, q):
        live.stream(t, q)
        for t_hold in holds:
            if abs(t - t_hold) < 1e-9:
                live.stream.draw(t, q)                 # this very state, not throttled
                seen[t_hold] = q.copy()
                reached[t_hold].set()
                holds[t_hold].wait(120)

    box = {}
    worker = threading.Thread(target=lambda: box.setdefault("r", simulate_built(built, observer)))
    worker.start()
    try:
        shots = []
        for t_hold in holds:
            assert reached[t_hold].wait(120), f"the run never reached t = {t_hold} s"
            assert worker.is_alive()
            img = screenshot(live.url, tmp_path / f"live_{t_hold}.png", tmp_path)
            shots.append(img)
            tip = fk_point(built.robot, seen[t_hold], "tip")
            x, y = live.stream.camera.project(tip, WIDTH, HEIGHT)
            ys, xs = np.nonzero(hue_mask(img, LINK_HUES["tip (red)"]))
            assert xs.size > 40 and np.hypot(xs.mean() - x, ys.mean() - y) < 15, (x, y)
            holds[t_hold].set()
        diff = np.abs(shots[0] - shots[1]).max(axis=2) > 0.15
        assert diff.mean() > 0.002, "the live page did not change while the run computed"
    finally:
        for e in holds.values():
            e.set()
        worker.join(120)
    summary = live.finish(box["r"], serve_for_s=0.1)
    assert summary.n_frames == 91 and not live.server.alive()


def test_oft_run_live_prints_its_url_and_cost_then_serves_the_run(tmp_path):
    """`oft run --live --serve-for 0.5`: exit 0, the loopback URL before the run, the live
    view's updates and drawing time after it, then the playable animation (31 frames for 1 s)."""
    proc = subprocess.run([sys.executable, "-m", "oft_control.cli", "run", "--duration", "1",
                           "--no-plots", "--out", str(tmp_path / "r"), "--live", "--serve-for",
                           "0.5"], capture_output=True, text=True, timeout=180,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    first = next(i for i, ln in enumerate(lines) if ln.startswith("live view on 127.0.0.1 only: "
                                                                    "http://127.0.0.1:"))
    assert first < next(i for i, ln in enumerate(lines) if ln.startswith("robot / trajectory"))
    assert any(ln.startswith("live view: ") and "updates" in ln and "time loop" in ln
               for ln in lines)
    assert any("playable at http://127.0.0.1:" in ln and "31 frames" in ln for ln in lines)


def test_live_flags_without_live_are_refused(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "oft_control.cli", "run", "--duration", "0.1",
                           "--no-plots", "--out", str(tmp_path / "r"), "--port", "7100"],
                          capture_output=True, text=True, timeout=120,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert proc.returncode == 2 and "--port needs --live" in proc.stderr
    assert not (tmp_path / "r").exists()
