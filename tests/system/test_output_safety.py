"""Output safety of `oft run` / `oft animate`: HTML files are overwritten only when oft wrote
them, changed robot files are noticed, and bad output targets or write errors are one clear
line (exit 2) found before the run simulates."""

from __future__ import annotations

import errno
import os
import shutil
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from oft_control import cli
from oft_control.experiments import run_spec
from oft_control.results import atomic
from oft_control.viz import animation
from oft_control.errors import ConfigError, ResultError
from oft_control.results.provenance import robot_files_digest
from oft_control.results.sim_result import SimResult
from oft_control.results.storage import save_result
from oft_control.model.catalog import URDF_DIR, load_robot


def _result(robot, duration: float = 0.3, dt: float = 0.05) -> SimResult:
    """A short synthetic motion of `robot` recorded with its URDF and files digest."""
    t = np.arange(0.0, duration + dt / 2, dt)
    q = pin.neutral(robot.model) + 0.3 * np.sin(t)[:, None] * np.ones(robot.nq)
    z = np.zeros_like(q)
    return SimResult(t=t, q=q, v=z, q_desired=q, qd_desired=z, tau_cmd=z, tau_applied=z,
                     theta_hat=np.zeros((t.size, 0)), filter_output=z, controller_state=z,
                     theta_true=np.zeros(0), torque_limit=np.ones(robot.nq),
                     config={"robot": {"name": robot.name, "urdf": str(robot.urdf_path),
                                       "files_digest": robot_files_digest(robot.urdf_path)}})


def _main(argv, capsys):
    code = cli.main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_foreign_html_is_never_overwritten(tmp_path, two_link):
    """A user's page.html is refused byte for byte; a file export_html wrote is replaced."""
    mine = tmp_path / "page.html"
    mine.write_bytes(b"<!DOCTYPE html><html><body>my thesis figures</body></html>")
    with pytest.raises(ConfigError, match="page.html' exists and was not written by oft_control"):
        animation.export_html(_result(two_link), mine)
    assert mine.read_bytes() == b"<!DOCTYPE html><html><body>my thesis figures</body></html>"
    ours = tmp_path / "anim.html"
    animation.export_html(_result(two_link, duration=0.3), ours)
    first = ours.stat().st_size
    animation.export_html(_result(two_link, duration=1.0), ours)
    assert animation.HTML_MARKER in ours.read_text()[:1024] and ours.stat().st_size > first


def test_html_disk_full_is_one_error_and_no_file(tmp_path, two_link, monkeypatch):
    """ENOSPC while writing the HTML: ConfigError naming the file; no file, no temporary file."""
    def full(fd, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(atomic, "write_all", full)
    with pytest.raises(ConfigError, match=r"anim.html'.*No space left on device"):
        animation.export_html(_result(two_link), tmp_path / "anim.html")
    assert list(tmp_path.iterdir()) == []


def test_edited_urdf_is_refused_unless_the_robot_is_given(tmp_path):
    """After the run the URDF's link length changes 1 → 1.6 m: the recorded drawing is refused,
    an explicit robot draws the new geometry."""
    urdf = tmp_path / "arm.urdf"
    shutil.copy(URDF_DIR / "two_link.urdf", urdf)
    robot = load_robot(str(urdf))
    result = _result(robot)
    assert animation.resolve_robot(result).urdf_path == urdf.resolve()
    text = urdf.read_text()
    urdf.write_text(text.replace('<origin xyz="1 0 0" rpy="0 0 0"/>\n    <axis',
                                 '<origin xyz="1.6 0 0" rpy="0 0 0"/>\n    <axis'))
    assert urdf.read_text() != text
    with pytest.raises(ResultError, match="changed since the run.*pass --robot"):
        animation.resolve_robot(result)
    drawn = animation.resolve_robot(result, str(urdf))
    assert drawn.model.jointPlacements[2].translation[0] == pytest.approx(1.6)


def test_animate_of_an_edited_urdf_fails_clearly(tmp_path, capsys):
    """`oft animate` of that result: exit 2, one line naming the URDF, no HTML written."""
    urdf = tmp_path / "arm.urdf"
    shutil.copy(URDF_DIR / "two_link.urdf", urdf)
    folder = save_result(_result(load_robot(str(urdf))), tmp_path / "res")
    urdf.write_text(urdf.read_text().replace('rpy="0 0 0"', 'rpy="0 0 0.1"', 1))
    code, _, err = _main(["animate", str(folder), "--html", str(tmp_path / "a.html")], capsys)
    assert code == 2 and str(urdf) in err and "changed since the run" in err
    assert err.count("\n") == 1 and not (tmp_path / "a.html").exists()


def _no_simulation(monkeypatch):
    def fail(*args, **kwargs):
        raise AssertionError("the run simulated before its outputs were checked")
    monkeypatch.setattr(run_spec, "simulate_built", fail)


NO_VISUAL = """<?xml version="1.0"?>
<robot name="bare">
  <link name="base"/>
  <link name="l1"><inertial><mass value="1"/><origin xyz="0.5 0 0"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0"/><axis xyz="0 0 1"/><limit effort="50" velocity="5" lower="-3" upper="3"/>
  </joint>
</robot>
"""


@pytest.mark.parametrize("case", ["html_is_folder", "html_is_foreign", "no_visual",
                                  "out_in_proc", "out_256_chars"])
def test_bad_output_targets_fail_before_the_run(tmp_path, capsys, monkeypatch, case):
    """Each bad target: exit 2, one line naming it, no traceback, nothing simulated or written."""
    _no_simulation(monkeypatch)
    out, extra, named = tmp_path / "res", [], None
    if case == "html_is_folder":
        (tmp_path / "page.html").mkdir()
        extra, named = ["--html", str(tmp_path / "page.html")], "is a folder"
    elif case == "html_is_foreign":
        (tmp_path / "page.html").write_text("<html>mine</html>")
        extra, named = ["--html", str(tmp_path / "page.html")], "not written by oft_control"
    elif case == "no_visual":
        (tmp_path / "bare.urdf").write_text(NO_VISUAL)
        extra = ["--robot", str(tmp_path / "bare.urdf"), "--html", str(tmp_path / "a.html")]
        named = "has no <visual> geometry"
    elif case == "out_in_proc":
        out, named = Path("/proc/x"), "/proc"
    else:
        out, named = tmp_path / ("a" * 256), "at most 255 bytes"
    before = sorted(p.name for p in tmp_path.iterdir())
    code, _, err = _main(["run", "--duration", "0.1", "--no-plots", "--out", str(out), *extra],
                         capsys)
    assert code == 2 and named in err and "Traceback" not in err and err.count("\n") == 1, err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_run_disk_full_is_one_line(tmp_path, capsys, monkeypatch):
    """ENOSPC while `oft run` saves: exit 2, one line naming the folder, no folder left."""
    def full(fd, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(atomic, "write_all", full)
    code, _, err = _main(["run", "--duration", "0.1", "--no-plots", "--out",
                          str(tmp_path / "res")], capsys)
    assert code == 2 and "No space left on device" in err and str(tmp_path / "res") in err
    assert err.count("\n") == 1 and list(tmp_path.iterdir()) == []


def test_runs_without_out_get_their_own_folders(tmp_path, capsys, monkeypatch):
    """Two runs without --out that pick the same name (same second: fresh_result_dir sees it
    free before either saves) write two folders (``…-2``), both loadable."""
    from oft_control.results import storage as results

    monkeypatch.chdir(tmp_path)
    same = tmp_path / "results" / "two_link-recommended-T1-20261214-234000"
    monkeypatch.setattr(run_spec, "fresh_result_dir", lambda root, label: same)
    for _ in range(2):
        code, _, err = _main(["run", "--duration", "0.1", "--no-plots"], capsys)
        assert code == 0, err
    folders = sorted(p.name for p in (tmp_path / "results").iterdir())
    assert folders == [same.name, same.name + "-2"]
    assert all(results.load_result(tmp_path / "results" / f).t[-1] == pytest.approx(0.1)
               for f in folders)


def test_refused_run_without_out_writes_no_folder(tmp_path, capsys, monkeypatch):
    """An infeasible run (T2 needs 29.4 N·m on joint 2) without --out creates no folder."""
    monkeypatch.chdir(tmp_path)
    code, _, err = _main(["run", "--trajectory", "T2"], capsys)
    assert code == 2 and "joint2 needs 29.4 N·m" in err
    assert not (tmp_path / "results").exists()


# --- issue 17: replace only when asked, re-check at the swap, oft's own bytes ---------------

def test_an_earlier_result_is_replaced_only_with_overwrite(tmp_path, capsys):
    """`--out` onto an earlier result: exit 2 naming it (robot, files), the folder byte for
    byte; with --overwrite the 0.2 s run replaces the 0.1 s one."""
    out = tmp_path / "arm3"
    assert _main(["run", "--duration", "0.1", "--no-plots", "--out", str(out)], capsys)[0] == 0
    before = _snapshot(out)
    code, _, err = _main(["run", "--duration", "0.2", "--no-plots", "--out", str(out)], capsys)
    assert code == 2 and "holds an earlier oft_control result (robot two_link, 0.1 s" in err
    assert "--overwrite" in err and err.count("\n") == 1 and _snapshot(out) == before
    code, _, err = _main(["run", "--duration", "0.2", "--no-plots", "--out", str(out),
                          "--overwrite"], capsys)
    assert code == 0, err
    from oft_control.results.storage import load_result
    assert load_result(out).t[-1] == pytest.approx(0.2)


def _snapshot(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_a_file_written_during_the_save_is_kept_and_the_save_refused(tmp_path):
    """The user writes notes.txt into the result folder while the figures are drawn (the
    window of item 2): the swap is refused, notes.txt and the earlier result stay byte for
    byte, and no hidden folder is left."""
    out = save_result(_result(load_robot("two_link")), tmp_path / "x")
    old = _snapshot(out)

    def figures(result, tmp):
        (out / "notes.txt").write_bytes(b"seen on the rig\n")     # the user, meanwhile
        (tmp / "fig.png").write_bytes(b"png")
    with pytest.raises(ResultError, match=r"now also holds notes.txt while this run"):
        save_result(_result(load_robot("two_link"), duration=0.5), out, figures=figures,
                    overwrite=True)
    assert _snapshot(out) == {**old, "notes.txt": b"seen on the rig\n"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x"]


def test_of_four_saves_at_once_onto_one_folder_exactly_one_wins(tmp_path):
    """Four writers (threads) all checked the missing folder and wait together right before
    the swap: one result lands, three fail with "while this run was being written", the
    folder holds the winner's bytes and nothing hidden remains (the parent lock serialises
    check + swap)."""
    import threading

    out, robot = tmp_path / "same", load_robot("two_link")
    barrier, outcomes = threading.Barrier(4), {}

    def figures(result, tmp):
        barrier.wait(timeout=30)

    def writer(k):
        try:
            save_result(_result(robot, duration=0.1 * (k + 1)), out, figures=figures)
            outcomes[k] = "ok"
        except ResultError as exc:
            outcomes[k] = str(exc)
    threads = [threading.Thread(target=writer, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    winners = [k for k, v in outcomes.items() if v == "ok"]
    assert len(outcomes) == 4 and len(winners) == 1, outcomes
    assert all("while this run was being written" in v for k, v in outcomes.items()
               if k != winners[0])
    from oft_control.results.storage import load_result
    assert load_result(out).t[-1] == pytest.approx(0.1 * (winners[0] + 1))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["same"]


def test_an_edited_oft_page_is_not_overwritten(tmp_path, two_link):
    """A page export_html wrote, then edited by the user (its generator tag kept): refused
    byte for byte; the unedited page is replaced."""
    page = tmp_path / "anim.html"
    animation.export_html(_result(two_link), page)
    assert animation.written_by_oft(page)
    edited = page.read_bytes().replace(b"<body>", b"<body><p>my caption</p>", 1)
    page.write_bytes(edited)
    with pytest.raises(ConfigError, match="generator tag but its bytes are not the ones"):
        animation.export_html(_result(two_link, duration=1.0), page)
    assert page.read_bytes() == edited


def test_bench_json_replaces_only_its_own_unedited_file(tmp_path, capsys):
    """`oft bench --json` onto a user's file or an edited bench file: exit 2 before timing,
    the file byte for byte; an unedited bench file is replaced."""
    from oft_control.bench import BENCH_FORMAT, check_json_target, save_json
    import json

    mine = tmp_path / "notes.json"
    mine.write_bytes(b'{"my": "data"}\n')
    code, _, err = _main(["bench", "--json", str(mine), "--quick"], capsys)
    assert code == 2 and "not a bench file oft_control wrote" in err and err.count("\n") == 1
    assert mine.read_bytes() == b'{"my": "data"}\n'
    ours = tmp_path / "bench.json"
    save_json({"rows": [1.0]}, ours)
    assert json.loads(ours.read_text())["format"] == BENCH_FORMAT
    save_json({"rows": [2.0]}, ours)                    # our own, unedited: replaced
    assert json.loads(ours.read_text())["rows"] == [2.0]
    edited = ours.read_bytes().replace(b"2.0", b"1.5")
    ours.write_bytes(edited)
    with pytest.raises(ConfigError, match="or it was edited since"):
        check_json_target(ours)
    assert ours.read_bytes() == edited


def test_a_doctored_legacy_folder_is_not_loaded(tmp_path):
    """A result turned into format 1 (digests and manifest removed, q scaled by 100 with
    metrics to match): load_result refuses it as unverifiable; a re-run may replace it."""
    import json
    from oft_control.results.storage import MANIFEST, check_output_folder, load_result

    folder = save_result(_result(load_robot("two_link")), tmp_path / "old")
    summary = json.loads((folder / "summary.json").read_text())
    summary["format_version"] = 1
    summary.pop("result_npz_sha256")
    (folder / "summary.json").write_text(json.dumps(summary))
    (folder / MANIFEST).unlink()
    with pytest.raises(ResultError, match="legacy format 1.*never read as a current result"):
        load_result(folder)
    assert check_output_folder(folder, overwrite=True) == folder


def test_a_result_without_its_manifest_is_not_loaded(tmp_path):
    """Format 2 with manifest.json deleted (so the summary's digest is unchecked): refused."""
    from oft_control.results.storage import MANIFEST, load_result

    folder = save_result(_result(load_robot("two_link")), tmp_path / "r")
    (folder / MANIFEST).unlink()
    with pytest.raises(ResultError, match="manifest.json is missing"):
        load_result(folder)


@pytest.mark.parametrize("exchange", [True, False])
def test_a_file_that_slips_in_after_the_check_is_swapped_back(tmp_path, monkeypatch, exchange):
    """A notes.txt added to the old result after the last check, right before the swap (a
    writer that ignores the lock): once the old content is moved aside it is compared again,
    put back with notes.txt byte for byte, and the save fails; with and without renameat2."""
    out = save_result(_result(load_robot("two_link")), tmp_path / "x")
    old = _snapshot(out)
    monkeypatch.setattr(atomic, "USE_EXCHANGE", exchange and atomic.USE_EXCHANGE)
    real = atomic.commit_folder

    def late_writer(tmp, target, unchanged=None):
        (Path(target) / "notes.txt").write_bytes(b"mine\n")
        return real(tmp, target, unchanged)
    monkeypatch.setattr(atomic, "commit_folder", late_writer)
    with pytest.raises(ResultError, match="now also holds notes.txt"):
        save_result(_result(load_robot("two_link"), duration=0.5), out, overwrite=True)
    assert _snapshot(out) == {**old, "notes.txt": b"mine\n"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x"]
