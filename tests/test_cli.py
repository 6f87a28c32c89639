"""The `oft run` command: defaults, results folder, and clear errors for bad input."""

import json

import pytest

from oft_control.cli import main


def _run(args, capsys):
    code = main(["run", *args])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_short_run_writes_results_and_summary(tmp_path, capsys):
    """A 2 s run writes result.npz, summary.json with the documented keys, and four figures."""
    out = tmp_path / "r"
    code, stdout, _ = _run(["--duration", "2", f"--out={out}", "--q0-offset=-0.02,0.01"], capsys)
    assert code == 0
    assert "final error" in stdout and "settling time" in stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["config"]["simulation"]["q0_offset"] == [-0.02, 0.01]
    assert summary["torque_limit_Nm"] == [150.0, 15.0]
    assert {p.name for p in out.iterdir()} >= {"result.npz", "summary.json", "tracking.png",
                                               "tracking_error.png", "parameters.png", "torques.png"}


@pytest.mark.parametrize("args, message", [
    (["--trajectory", "T2"], "joint2 needs 29.4 N·m, has 15.0"),
    (["--torque-limit", "150,15,3"], "3 values; two_link has 2 joints"),
    (["--q0-offset=0.1"], "q0_offset = [0.1] needs 2 values"),
    (["--torque-limit", "150,-1"], "must be finite and > 0"),
])
def test_refused_before_simulating(tmp_path, capsys, args, message):
    """Infeasible or malformed requests exit 2 with the numbers, and write nothing."""
    code, _, err = _run([*args, "--out", str(tmp_path / "r")], capsys)
    assert code == 2 and message in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("args, message", [
    (["--preset", "fast"], "invalid choice: 'fast'"),
    (["--trajectory", "T9"], "invalid choice: 'T9'"),
    (["--dt", "0"], "--dt: 0 must be a finite number > 0"),
    (["--duration", "-1"], "--duration: -1 must be a finite number > 0"),
    (["--torque-limit", "a,b"], "not a comma-separated list"),
])
def test_argument_errors(capsys, args, message):
    """argparse-level errors exit 2 and name the value and what is valid."""
    with pytest.raises(SystemExit) as exc:
        main(["run", *args])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_unrelated_output_folder_is_never_overwritten(tmp_path, capsys):
    """An existing folder that is not a result is refused before the run; its files stay."""
    keep = tmp_path / "mine"
    keep.mkdir()
    (keep / "notes.txt").write_text("keep me")
    code, _, err = _run(["--duration", "1", "--out", str(keep), "--no-plots"], capsys)
    assert code == 2 and "not an oft_control result" in err
    assert (keep / "notes.txt").read_text() == "keep me"
