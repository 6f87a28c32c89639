"""`oft plot`, `oft compare`, `oft export` on saved results: what they write, that they never
overwrite a user's file, and that a tampered result is refused (checked by `load_result`)."""

from __future__ import annotations

import csv
import hashlib
import json

import numpy as np
import pytest

from oft_control.cli import main
from oft_control.errors import ResultError
from oft_control.results.export import export_csv
from oft_control.results.sim_result import SimResult
from oft_control.results.storage import (check_output_folder, load_result, read_manifest,
                                         save_result)

PRISMATIC_URDF = """<?xml version="1.0"?>
<robot name="slider"><link name="base"/><link name="a"/><link name="b"/>
  <joint name="turn" type="revolute"><parent link="base"/><child link="a"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
  <joint name="slide#1" type="prismatic"><parent link="a"/><child link="b"/>
    <limit lower="0" upper="1" effort="50" velocity="1"/></joint>
</robot>"""


def synthetic_result(tmp_path, robot: str = "slider", scale: float = 1.0, seed: int = 0):
    """A 2-joint, 3-parameter result (6 s at 10 ms) with random smooth signals; its config
    names `robot` and a URDF whose second joint is prismatic."""
    urdf = tmp_path / "slider.urdf"
    urdf.write_text(PRISMATIC_URDF)
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 6.0, 601)
    wave = np.sin(np.outer(t, [1.0, 1.7])) * scale
    q_d = wave + 0.1
    q = q_d - 1e-3 * np.exp(-t)[:, None] * rng.uniform(0.5, 1.0, 2)
    return SimResult(
        t=t, q=q, v=np.gradient(q, t, axis=0), q_desired=q_d,
        qd_desired=np.gradient(q_d, t, axis=0), tau_cmd=3 * wave, tau_applied=3 * wave,
        theta_hat=np.outer(1 - np.exp(-t), [1.0, 2.0, 3.0]), filter_output=0.1 * wave,
        controller_state=rng.normal(size=(601, 3)), theta_true=np.array([1.0, 2.0, 3.1]),
        torque_limit=np.array([10.0, 50.0]), joint_names=["turn", "slide#1"],
        config={"robot": {"name": robot, "urdf": str(urdf)},
                "controller": {"name": "adaptive_oft"}})


def saved(tmp_path, name: str, **kwargs):
    return save_result(synthetic_result(tmp_path, **kwargs), tmp_path / name)


def read_table(path):
    """(comment lines, header, float rows) of an exported CSV, with the csv module only."""
    lines = path.read_text(encoding="utf-8").splitlines()
    comments = [line for line in lines if line.startswith("#")]
    body = list(csv.reader(line for line in lines if not line.startswith("#")))
    return comments, body[0], np.array(body[1:], dtype=float)


def test_export_round_trip_is_exact_with_names_and_units(tmp_path, capsys):
    # Figures checked: every exported number reads back to the identical float64; headers
    # carry the unit of each column (m, m/s, N for the prismatic joint); '#' is replaced.
    folder = saved(tmp_path, "run")
    assert main(["export", str(folder)]) == 0
    out = capsys.readouterr().out
    assert 'pandas.read_csv(path, comment="#")' in out
    result = load_result(folder)
    comments, header, data = read_table(folder / "joints.csv")
    assert header[:3] == ["t [s]", "q.turn [rad]", "q.slide_1 [m]"]
    assert "v.slide_1 [m/s]" in header and "tau_applied.slide_1 [N]" in header
    assert "tau_cmd.turn [N·m]" in header
    assert any("torque limits: turn 10 N·m, slide_1 50 N" in c for c in comments)
    columns = {name: data[:, k] for k, name in enumerate(header)}
    np.testing.assert_array_equal(columns["t [s]"], result.t)
    np.testing.assert_array_equal(columns["q.slide_1 [m]"], result.q[:, 1])
    np.testing.assert_array_equal(columns["error.turn [rad]"], result.tracking_error[:, 0])
    np.testing.assert_array_equal(columns["v_desired.turn [rad/s]"], result.qd_desired[:, 0])
    _, header, data = read_table(folder / "parameters.csv")
    assert header == ["t [s]", "theta_hat.1 [SI]", "theta_hat.2 [SI]", "theta_hat.3 [SI]"]
    np.testing.assert_array_equal(data[:, 1:], result.theta_hat)
    _, header, data = read_table(folder / "controller.csv")
    np.testing.assert_array_equal(data[:, 3:], result.controller_state)
    # The files are oft's now: listed in the manifest with their digests, result still loads.
    files = read_manifest(folder)
    for name in ("joints.csv", "parameters.csv", "controller.csv"):
        assert files[name]["sha256"] == hashlib.sha256((folder / name).read_bytes()).hexdigest()
    load_result(folder)
    assert check_output_folder(folder) == folder       # a re-run may still replace it


def test_export_without_parameters_writes_no_parameters_file(tmp_path):
    result = synthetic_result(tmp_path)
    result.theta_hat = np.zeros((601, 0))
    assert sorted(export_csv(result)) == ["controller.csv", "joints.csv"]


def test_outputs_never_overwrite_a_users_file(tmp_path, capsys):
    folder = saved(tmp_path, "run")
    (folder / "parameters.csv").write_text("mine\n")
    assert main(["export", str(folder)]) == 2
    err = capsys.readouterr().err
    assert "already holds parameters.csv, which oft_control did not write" in err
    assert not (folder / "joints.csv").exists()                  # nothing was written
    assert (folder / "parameters.csv").read_text() == "mine\n"
    (folder / "parameters.csv").unlink()
    assert main(["export", str(folder)]) == 0
    assert main(["export", str(folder)]) == 0                     # its own files: replaced
    with open(folder / "joints.csv", "a") as fh:                 # edited by the user since
        fh.write("0,0\n")
    assert main(["export", str(folder)]) == 2
    assert "did not write (or which was changed since)" in capsys.readouterr().err
    # --out into a user's folder: their files stay, oft's files are added beside them.
    user = tmp_path / "mine"
    user.mkdir()
    (user / "notes.txt").write_text("keep")
    assert main(["export", str(folder), "--out", str(user)]) == 0
    assert (user / "notes.txt").read_text() == "keep" and (user / "joints.csv").is_file()
    (user / "manifest.json").write_text("{}")
    assert main(["export", str(folder), "--out", str(user)]) == 2
    assert "was not written by oft_control" in capsys.readouterr().err


def test_plot_writes_the_run_figures_as_ofts_files(tmp_path, capsys):
    folder = saved(tmp_path, "run")
    assert main(["plot", str(folder)]) == 0
    names = ("tracking.png", "tracking_error.png", "parameters.png", "torques.png")
    files = read_manifest(folder)
    for name in names:
        data = (folder / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
        assert files[name]["sha256"] == hashlib.sha256(data).hexdigest()
    load_result(folder)
    assert check_output_folder(folder) == folder


@pytest.mark.parametrize("command", [["plot"], ["export"], ["compare", "--no-plots"]])
@pytest.mark.parametrize("tamper", ["summary", "npz"])
def test_a_tampered_result_is_refused(tmp_path, capsys, command, tamper):
    folder = saved(tmp_path, "run")
    other = saved(tmp_path, "other")
    if tamper == "summary":
        summary = json.loads((folder / "summary.json").read_text())
        summary["config"]["controller"]["name"] = "edited"
        (folder / "summary.json").write_text(json.dumps(summary))
        words = "summary.json was changed after it was written"
    else:
        data = bytearray((folder / "result.npz").read_bytes())
        data[len(data) // 2] ^= 0xFF
        (folder / "result.npz").write_bytes(bytes(data))
        words = "does not match"
    args = command[:1] + [str(folder)] + ([str(other)] if command[0] == "compare" else [])
    assert main(args + command[1:]) == 2
    assert words in capsys.readouterr().err
    assert not (folder / "joints.csv").exists() and not (folder / "tracking.png").exists()


def test_compare_table_and_figures(tmp_path, capsys):
    a, b = saved(tmp_path, "a"), saved(tmp_path, "b", scale=1.5, seed=1)
    out = tmp_path / "cmp"
    assert main(["compare", str(a), str(b), "--out", str(out)]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed[0].split()[:3] == ["result", "controller", "preset"]
    ma, mb = load_result(a).metrics(), load_result(b).metrics()
    # The table's figures are those of SimResult.metrics(); peak |τ|/τ_max the worst joint's.
    assert f"{ma['final_error_rad']:.3e}" in printed[2] and str(a) in printed[2]
    peak = mb["peak_torque_applied_Nm"]
    assert f"{100 * max(peak[0] / 10, peak[1] / 50):.1f} %" in printed[3]
    with open(out / "comparison.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["folder"] for r in rows] == [str(a), str(b)]
    assert float(rows[1]["final_error_rad"]) == mb["final_error_rad"]
    for name in ("error_envelopes.png", "torque_vs_limit.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"


def test_compare_refuses_runs_of_different_robots(tmp_path, capsys):
    a, b = saved(tmp_path, "a"), saved(tmp_path, "b", robot="other_arm")
    assert main(["compare", str(a), str(b), "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert f"{b} is a run of other_arm" in err and "compares runs of one robot" in err
    assert main(["compare", str(a)]) == 2
    assert "needs two or more RESULT_DIRs, got 1" in capsys.readouterr().err


def test_write_owned_files_refuses_a_version_1_result(tmp_path):
    from oft_control.results.storage import write_owned_files

    folder = saved(tmp_path, "run")
    (folder / "manifest.json").unlink()
    with pytest.raises(ResultError, match="version-1 result"):
        write_owned_files(folder, {"joints.csv": b"x"})
