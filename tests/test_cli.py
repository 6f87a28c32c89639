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
    (["--q0-offset=nan,0"], "q0_offset = [nan, 0.0] must hold finite numbers"),
    (["--gain", "sigma=5,6"], "gain sigma = [5.0, 6.0] takes one value"),
    (["--home", "0.1,0.2"], "home applies to the 'home' trajectory only"),
    (["--trajectory", "T9"], "trajectory 'T9' is not available on two_link; valid: ['T1', "
                             "'T2', 'T3', 'home'] or a trajectory file (.csv, .toml)"),
    (["--trajectory", "missing.csv"], "trajectory file 'missing.csv' cannot be read"),
])
def test_refused_before_simulating(tmp_path, capsys, args, message):
    """Infeasible or malformed requests exit 2 with the numbers, and write nothing."""
    code, _, err = _run([*args, "--out", str(tmp_path / "r")], capsys)
    assert code == 2 and message in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("args, message", [
    (["--preset", "fast"], "invalid choice: 'fast'"),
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


def test_output_below_a_file_is_a_clear_error(tmp_path, capsys):
    """--out under a path whose parent is a file: one error line, exit 2 (no traceback)."""
    (tmp_path / "afile").write_text("x")
    code, _, err = _run(["--duration", "1", "--out", str(tmp_path / "afile" / "sub")], capsys)
    assert code == 2 and "a parent is a file" in err and "Traceback" not in err


def test_html_target_that_is_not_html_is_refused(tmp_path, capsys):
    """--html onto an existing non-HTML file (e.g. a summary.json) is refused before the run."""
    precious = tmp_path / "summary.json"
    precious.write_text("{}")
    code, _, err = _run(["--duration", "1", "--no-plots", "--out", str(tmp_path / "r"),
                         "--html", str(precious)], capsys)
    assert code == 2 and "is not an .html file" in err
    assert precious.read_text() == "{}" and not (tmp_path / "r").exists()


def test_sampled_sensor_options(tmp_path, capsys):
    """--sample-rate 1000 --encoder-counts 65536: the run is sampled and the config says so."""
    out = tmp_path / "s"
    code, stdout, _ = _run(["--duration", "1", "--no-plots", "--out", str(out), "--sample-rate",
                            "1000", "--encoder-counts", "65536"], capsys)
    assert code == 0 and "1000 Hz sampled, zero-order hold, 65536 counts/rev" in stdout
    sensor = json.loads((out / "summary.json").read_text())["config"]["simulation"]["sensor"]
    assert sensor["sample_rate_hz"] == 1000.0 and sensor["encoder_counts_per_rev"] == 65536


def test_encoder_without_sample_rate_is_refused(capsys):
    """Quantization needs a sample rate: a clear error, exit 2."""
    code, _, err = _run(["--encoder-counts", "4096"], capsys)
    assert code == 2 and "need sample_rate_hz" in err
