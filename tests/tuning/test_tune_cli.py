"""`oft tune` end to end (tiny budget), the preset file it writes, `oft run --preset-file`
and ``[[controllers]] preset_file`` in experiment files."""

import logging
import shlex

import pytest

from oft_control.cli import main
from oft_control.controllers import load_preset_file
from oft_control.errors import ConfigError
from oft_control.experiments.build import build_experiment_run
from oft_control.experiments.spec import expand_runs, load_experiment

TUNE = ["tune", "two_link", "--trials", "2", "--batch", "2", "--monte-carlo", "2",
        "--duration", "2", "--sample-rate", "1000", "--encoder-counts", "65536",
        "--noise-std", "1e-4", "--no-progress", "--write-unsettled"]


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    out = tmp_path_factory.mktemp("tune") / "p.toml"
    argv = [*TUNE, "--out", str(out)]
    assert main(argv) == 1            # 2 trials of 2 s do not settle: written as asked
    return out, argv


def test_tune_writes_preset_report_and_figure(tuned, capsys):
    """The preset loads back with the task in [tuned_for] and the exact command; the report
    names best and runner-up; the figure is a PNG."""
    out, argv = tuned
    preset = load_preset_file(out)
    assert preset.command == "oft " + shlex.join(argv)
    assert preset.tuned_for == {
        "robot": "two_link", "trajectory": "T1", "torque_limit": [150.0, 15.0],
        "theta0_scale": 0.0, "monte_carlo": 2, "duration": 2.0, "dt": 0.001,
        "sensor": {"sample_rate_hz": 1000.0, "encoder_counts_per_rev": 65536,
                   "noise_std_rad": 1e-4, "delay_samples": 0},
        "plant": {"engine": "pinocchio"},
        "uncertainty": {"inertia_pct": 10.0, "friction_pct": 50.0, "armature_pct": 50.0,
                        "q0_spread": 0.01}}
    assert len(preset.gains["k_damping"]) == 2 and len(preset.gains["adaptation_gain"]) == 5
    report = out.with_suffix(".md").read_text()
    assert "## Best" in report and "## Runner-up" in report and preset.command in report
    assert out.with_name("p_convergence.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not [p.name for p in out.parent.iterdir() if p.name.startswith(".")]


def _run(args, capsys, caplog):
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        code = main(["run", "--duration", "2", "--no-plots", *args])
    return code, capsys.readouterr(), [r.getMessage() for r in caplog.records]


def test_run_with_the_preset_warns_only_on_another_task(tuned, tmp_path, capsys, caplog):
    """Used as tuned: only the warning that it was written unsettled, the file's gains in the
    run; at `oft run`'s default θ̂(0) = 0.8 θ (closer to θ than the tuned 0: no θ̂(0)
    warning, the one convention) and without the sensor: a warning naming the sensor only."""
    out, _ = tuned
    unsettled = "written by oft tune --write-unsettled"
    same = ["--preset-file", str(out), "--theta0-scale", "0", "--sample-rate", "1000",
            "--encoder-counts", "65536", "--noise-std", "1e-4"]
    code, _, warnings = _run([*same, "--out", str(tmp_path / "a")], capsys, caplog)
    assert code == 0 and len(warnings) == 1 and unsettled in warnings[0]
    code, _, warnings = _run(["--preset-file", str(out), "--out", str(tmp_path / "b")], capsys,
                             caplog)
    assert code == 0
    text = " ".join(w for w in warnings if unsettled not in w)
    assert "sensor: tuned for" in text and "theta0_scale" not in text


def test_preset_of_another_robot_is_refused(tmp_path, capsys):
    """A 6-joint preset on the 2-joint arm: exit 2, the message names the counts and the robot
    it was tuned for; nothing is simulated (no results folder)."""
    six = tmp_path / "ur5.toml"
    six.write_text('[preset]\nname = "ur5"\ncontroller = "adaptive_oft"\n\n[tuned_for]\n'
                   'robot = "ur5"\n\n[gains]\nk_damping = [1.0, 1, 1, 1, 1, 1]\n'
                   'k_stiffness = [1.0, 1, 1, 1, 1, 1]\nsigma = 10.0\nfilter_pole = 30.0\n'
                   'filter_gain = 90.0\nadaptation_gain = 1.0\nxi = 0.2\n')
    code = main(["run", "--preset-file", str(six), "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert code == 2
    assert "gains.k_damping has 6 values but two_link has 2 joints" in err
    assert "another robot (tuned for 'ur5')" in err and str(six) in err
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("args, message", [
    (["--monte-carlo", "0"], "monte carlo size 0: expected a whole number ≥ 1"),
    (["--space-override", "stiffness=1,2"], "'stiffness': unknown name"),
    (["--torque-limit", "150,5"], "joint2 needs"),
    (["--out", "p.txt"], "ending in .toml"),
    (["--error-margin", "1"], "error margin 1.0: expected a fraction in [0, 1)"),
])
def test_tune_refuses_bad_input_with_exit_2(tmp_path, capsys, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    code = main([*TUNE, "--out", "p.toml", *args])
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err
    assert not (tmp_path / "p.toml").exists() and not (tmp_path / "p.study").exists()


EXPERIMENT = """
[experiment]
name = "tuned"

[simulation]
duration = 1.0
theta0_scale = 0.0

[[controllers]]
name = "adaptive_oft"
label = "tuned"
preset_file = "{preset}"
"""


def test_experiment_preset_file_is_relative_to_the_file(tuned, tmp_path):
    """A relative preset_file is found next to the experiment file and its gains are the
    run's; a preset of another robot is refused naming the file."""
    out, _ = tuned
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "p.toml").write_bytes(out.read_bytes())
    exp = tmp_path / "sub" / "exp.toml"
    exp.write_text(EXPERIMENT.format(preset="p.toml"))
    runs = expand_runs(load_experiment(exp))
    run = build_experiment_run(runs[0], str(exp))
    want = load_preset_file(out).gains
    assert run.controller.gains.k_damping.tolist() == want["k_damping"]
    assert run.controller.gains.adaptation_gain.tolist() == want["adaptation_gain"]
    assert "preset_files" in runs[0].inputs
    six = tmp_path / "sub" / "six.toml"
    six.write_text(out.read_text().replace("k_damping = [", "k_damping = [1.0, 1.0, 1.0, "))
    exp.write_text(EXPERIMENT.format(preset="six.toml"))
    with pytest.raises(ConfigError, match="has 5 values but two_link has 2 joints"):
        build_experiment_run(expand_runs(load_experiment(exp))[0], str(exp))


def test_verify_reports_the_worst_case_of_a_preset(tuned, tmp_path, capsys):
    """--verify on 3 fresh members: one line with 3 members, the worst final error, and the
    same figures for the same seed twice; nothing written next to --out."""
    out, _ = tuned
    argv = [*TUNE, "--monte-carlo", "3", "--seed", "7", "--verify", str(out),
            "--out", str(tmp_path / "x.toml")]
    assert main(argv) in (0, 1)
    first = capsys.readouterr().out
    assert f"{out}: 3 members, worst settling time" in first and "worst final error" in first
    main(argv)
    assert capsys.readouterr().out == first
    assert list(tmp_path.iterdir()) == []


def test_friction_preset_carries_its_friction_gains(tmp_path, capsys):
    """--adapt-friction viscous+coulomb adds 2 columns per joint: Γ has 5 + 4 = 9 values and
    gamma_friction is searched; the preset runs with the same terms and is refused without."""
    out = tmp_path / "f.toml"
    assert main([*TUNE, "--adapt-friction", "viscous+coulomb", "--out", str(out)]) == 1
    preset = load_preset_file(out)
    assert len(preset.gains["adaptation_gain"]) == 9
    assert preset.tuned_for["adapt_friction"] == "viscous+coulomb"
    assert "gamma_friction" in out.with_suffix(".md").read_text()
    run = ["run", "--duration", "1", "--no-plots", "--theta0-scale", "0", "--preset-file",
           str(out)]
    assert main([*run, "--adapt-friction", "viscous+coulomb", "--out", str(tmp_path / "a")]) == 0
    capsys.readouterr()
    assert main([*run, "--out", str(tmp_path / "b")]) == 2
    assert "has 9 values but the regressor of two_link has 5 parameters" in \
        capsys.readouterr().err


@pytest.mark.parametrize("name, sensor, bound", [
    ("two_link_16bit_noise", ["--sample-rate", "1000", "--encoder-counts", "65536",
                              "--noise-std", "1e-4"], 2.0),     # measured 1.54 s (20 fresh)
    ("two_link_perfect_sensor", [], 1.0),                        # measured 0.77 s (100 fresh)
])
def test_shipped_presets_meet_their_claims(name, sensor, bound, tmp_path, capsys):
    """The bundled tuned presets from θ̂(0) = 0 on 3 fresh members (seed 100, 6 s): the worst
    settles below 1e-3 rad within `bound` s and nothing is clipped."""
    from pathlib import Path

    import oft_control
    path = Path(oft_control.__file__).parent / "presets" / f"{name}.toml"
    assert load_preset_file(path).tuned_for["theta0_scale"] == 0.0
    assert main(["tune", "two_link", "--duration", "6", "--monte-carlo", "3", "--seed", "100",
                 *sensor, "--verify", str(path), "--out", str(tmp_path / "x.toml")]) == 0
    line = capsys.readouterr().out
    settle = float(line.split("worst settling time (1e-3 rad) ")[1].split(" s")[0])
    assert settle < bound and "clipped 0.000 %" in line


FRICTION_2L = ["--torque-limit", "150,15", "--sample-rate", "1000", "--encoder-counts", "65536",
               "--adapt-friction", "viscous+coulomb", "--theta0-scale", "0.8"]
FRICTION_PRESET = "examples/presets/two_link_friction_16bit.toml"


def test_two_link_friction_preset_meets_its_claim(tmp_path, capsys):
    """examples/presets/two_link_friction_16bit.toml on 3 fresh CICESE-friction plant draws
    (seed 100, 6 s, θ̂(0) = 0.8 θ): the worst settles within 2 s (1.09 s on 20 draws of 20 s),
    never clipped."""
    from pathlib import Path
    path = Path(__file__).resolve().parents[2] / FRICTION_PRESET
    assert main(["tune", "two_link", "--duration", "6", "--monte-carlo", "3", "--seed", "100",
                 "--friction", "cicese_two_link", *FRICTION_2L, "--verify", str(path),
                 "--out", str(tmp_path / "x.toml")]) == 0
    line = capsys.readouterr().out
    settle = float(line.split("worst settling time (1e-3 rad) ")[1].split(" s")[0])
    assert settle < 2.0 and "clipped 0.000 %" in line


def test_inertia_error_defaults_to_0_on_mujoco(tmp_path, capsys):
    """Without --inertia-error, --plant mujoco draws no inertias (as --help says) instead of
    refusing the default 10 %; an explicit 10 is still refused (exit 2, naming the flag)."""
    from pathlib import Path
    path = Path(__file__).resolve().parents[2] / FRICTION_PRESET
    argv = ["tune", "two_link", "--duration", "0.5", "--monte-carlo", "2", "--plant", "mujoco",
            "--friction-model", "viscous+coulomb", "--viscous", "2.288,0.175",
            "--coulomb", "7.17,1.734", *FRICTION_2L, "--verify", str(path),
            "--out", str(tmp_path / "x.toml")]
    assert main(argv) in (0, 1)
    assert "±0 % inertial parameters" in capsys.readouterr().err
    assert main([*argv, "--inertia-error", "10"]) == 2
    assert "--inertia-error 10: the mujoco plant" in capsys.readouterr().err
