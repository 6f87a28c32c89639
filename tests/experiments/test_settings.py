"""The run settings table (`experiments.settings`): one entry reaches the flags of ``oft run``
and ``oft tune``, the experiment file's keys, the built `SimulationOptions` and the resume
fingerprint of ``oft tune``; bad values are refused naming the flag or key and what is valid."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from oft_control import cli
from oft_control.cli.args import GROUP_VALUES, run_spec_from_args
from oft_control.errors import ConfigError
from oft_control.experiments.build import build_experiment_run
from oft_control.experiments.sections import SECTIONS
from oft_control.experiments.settings import (COMMANDS, GROUPS, KINDS, RUN_SETTINGS, RunSpec,
                                              command_settings, options_settings)
from oft_control.experiments.spec import expand_runs, parse_experiment
from oft_control.simulation import BACKENDS, SimulationOptions

ROOT = Path(__file__).resolve().parents[2]


def _args(*argv: str):
    return cli.build_parser().parse_args(list(argv))


def test_every_entry_is_well_formed():
    """Kinds, groups, commands and experiment sections of every entry are known ones; each
    flag is unique; a group setting a command offers has a reader of the parsed options."""
    flags = [s.flag for s in RUN_SETTINGS.values() if s.flag]
    assert len(flags) == len(set(flags))
    assert list(RUN_SETTINGS) == [f.name for f in dataclasses.fields(RunSpec)]
    for s in RUN_SETTINGS.values():
        assert s.kind in KINDS and set(s.commands) <= set(COMMANDS), s.name
        assert (s.kind == "group") == (s.group is not None) and s.group in (None, *GROUPS)
        assert s.section in (None, "controllers", *SECTIONS), s.name
        assert not s.commands or s.flag or s.kind == "group", s.name
        if s.kind == "group" and s.commands:
            assert s.name in GROUP_VALUES, s.name
        assert f"\n        {s.name}: " in str(RunSpec.__doc__), \
            f"{s.name}: document it in RunSpec's Attributes"


def test_options_entries_are_the_simulation_options_fields_with_their_defaults():
    """Every entry marked ``options`` is a `SimulationOptions` field with the same default
    (π rad, 1 step, auto …: the options' own defaults), and the backend's choices are the
    simulation's `BACKENDS`."""
    fields = {f.name: f for f in dataclasses.fields(SimulationOptions)}
    for s in options_settings():
        assert s.name in fields, s.name
        default = fields[s.name].default
        if default is dataclasses.MISSING:
            default = fields[s.name].default_factory()
        assert getattr(RunSpec(), s.name) == default, s.name
    assert {s.name for s in options_settings()} == {"q0_offset", "duration", "dt", "sensor",
                                                    "error_bound", "log_every", "backend"}
    assert RUN_SETTINGS["backend"].valid_choices() == list(BACKENDS)


def test_log_every_and_backend_reach_oft_run_and_the_built_options():
    """``oft run --log-every 10 --backend numpy`` gives a RunSpec with 10 and numpy, and the
    run builder's options carry them (what the loop reads)."""
    from oft_control.experiments.run_spec import build_run

    args = _args("run", "--duration", "0.2", "--log-every", "10", "--backend", "numpy")
    spec = run_spec_from_args(args, "run")
    assert (spec.log_every, spec.backend, spec.duration) == (10, "numpy", 0.2)
    options = build_run(spec).options
    assert (options.log_every, options.backend, options.error_bound) == (10, "numpy", math.pi)


def test_a_logged_run_keeps_every_kth_step():
    """log_every = 10 on 0.2 s at dt = 1 ms (200 steps): 21 logged samples (0, 10, …, 200),
    the first and the last step among them."""
    from oft_control.experiments.run_spec import run

    result = run(RunSpec(duration=0.2, log_every=10))
    assert len(result.t) == 21
    assert result.t[0] == 0.0 and result.t[-1] == pytest.approx(0.2)


@pytest.mark.parametrize("argv, message", [
    (("--log-every", "0"), "argument --log-every: 0 must be ≥ 1"),
    (("--log-every", "x"), "argument --log-every: 'x' is not a whole number"),
    (("--backend", "gpu"), "argument --backend: invalid choice: 'gpu'"),
])
def test_bad_flags_name_the_flag_and_what_is_valid(capsys, argv, message):
    """argparse refuses a bad value naming the flag and the valid range or choices."""
    with pytest.raises(SystemExit):
        _args("run", *argv)
    assert message in capsys.readouterr().err


def test_oft_tune_takes_its_own_defaults_and_not_the_run_only_flags(capsys):
    """``oft tune`` defaults to 6 s runs from θ̂(0) = 0 (its table entries' per-command
    defaults); --log-every is not one of its flags."""
    spec = run_spec_from_args(_args("tune", "two_link"), "tune")
    assert (spec.robot, spec.duration, spec.theta0_scale, spec.log_every) == ("two_link", 6.0,
                                                                            0.0, 1)
    assert "log_every" not in {s.name for s in command_settings("tune")}
    with pytest.raises(SystemExit):
        _args("tune", "two_link", "--log-every", "10")
    assert "unrecognized arguments: --log-every" in capsys.readouterr().err


def _experiment(simulation: dict, trajectory: dict | None = None, robot: str = "two_link"):
    doc = {"simulation": {"duration": 0.2, **simulation}, "robot": {"name": robot},
           "controllers": [{"name": "adaptive_oft"}]}
    if trajectory is not None:
        doc["trajectory"] = trajectory
    return parse_experiment(doc, "e.toml")


def test_log_every_backend_and_error_bound_reach_an_experiment_runs_options():
    """[simulation] log_every, backend and error_bound are keys of experiment files; the run's
    options are the run builder's (its noise seed the run's own)."""
    spec = _experiment({"log_every": 5, "backend": "numpy", "error_bound": 1.5})
    run = expand_runs(spec)[0]
    built = build_experiment_run(run, spec.source)
    assert (built.options.log_every, built.options.backend) == (5, "numpy")
    assert built.options.error_bound == 1.5 and built.options.duration == 0.2
    assert built.options.sensor.seed == run.seed % 2 ** 32


@pytest.mark.parametrize("simulation, message", [
    ({"log_every": 0}, "e.toml: simulation.log_every = 0: expected a whole number ≥ 1"),
    ({"log_every": 1.5}, "simulation.log_every: expected a whole number, got 1.5"),
    ({"backend": "gpu"}, "simulation.backend = 'gpu': expected one of ['auto', 'numba', "
                         "'numpy']"),
    ({"theta0_scale": -1}, "simulation.theta0_scale = -1.0: expected a number ≥ 0"),
    ({"duration": 0}, "simulation.duration = 0.0: expected a number > 0 (s)"),
])
def test_bad_keys_name_the_key_and_what_is_valid(simulation, message):
    """Bounds and choices come from the table: the key, the value and the valid range."""
    with pytest.raises(ConfigError) as info:
        _experiment(simulation)
    assert message in str(info.value)


def test_home_and_amplitude_are_experiment_keys_as_they_are_flags():
    """[trajectory] home and amplitude reach the RunSpec as --home and --amplitude do:
    on my_arm, home = (0.3, −0.6, 0) rad is the trajectory's offset and amplitude 0.1 rad the sum
    of each joint's two sines' amplitudes (0.7 A + 0.3 A)."""
    urdf = str(ROOT / "examples" / "my_arm" / "urdf" / "my_arm.urdf")
    spec = _experiment({}, {"home": [0.3, -0.6, 0.0], "amplitude": 0.1}, robot=urdf)
    traj = build_experiment_run(expand_runs(spec)[0], spec.source).controller.trajectory
    assert traj.offset == pytest.approx([0.3, -0.6, 0.0])
    assert traj.amplitudes.sum(axis=1) == pytest.approx([0.1, 0.1, 0.1])
    with pytest.raises(ConfigError, match=r"trajectory.amplitude = -0.1: expected a number > 0"):
        _experiment({}, {"amplitude": -0.1})


def test_a_study_written_before_a_setting_existed_resumes_at_its_default(tmp_path):
    """A stored fingerprint without log_every/backend/error_bound (an earlier oft_control)
    equals today's at their defaults, and differs from today's with log_every = 10."""
    from oft_control.tuning.study import TuneRequest, differences, with_later_settings

    fingerprint = TuneRequest(spec=RunSpec(), trials=2, study_dir=tmp_path).fingerprint()
    old = {**fingerprint, "task": {k: v for k, v in fingerprint["task"].items()
                                   if k not in ("log_every", "backend", "error_bound")}}
    assert differences(old, fingerprint) != []
    assert differences(with_later_settings(old), fingerprint) == []
    other = TuneRequest(spec=RunSpec(log_every=10), trials=2, study_dir=tmp_path).fingerprint()
    assert differences(with_later_settings(old), other) == ["task.log_every: study 1, now 10"]


def test_the_docs_table_lists_every_setting_as_the_table_does():
    """docs/running.md's run-settings table is `markdown_rows()` (one row per RunSpec field):
    a new entry needs its row, an edited flag or key shows there."""
    from oft_control.experiments.settings import markdown_rows

    text = (ROOT / "docs" / "running.md").read_text()
    section = text.split("## Run settings: one table", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("| `")]
    assert rows == markdown_rows()
    assert len(rows) == len(RUN_SETTINGS)


def test_file_settings_are_relative_to_the_experiment_file(tmp_path):
    """The settings marked ``path`` (theta0_file, preset_file) are made absolute against the
    experiment file's folder, in their tables and as sweep values; other strings stay."""
    from oft_control.experiments.inputs import resolve_relative_paths
    from oft_control.experiments.settings import path_settings

    assert {s.name for s in path_settings()} == {"theta0_file", "preset_file"}
    data = {"simulation": {"theta0_file": "t.json", "backend": "numpy"},
            "controllers": [{"name": "adaptive_oft", "preset_file": "p.toml"}],
            "sweep": {"simulation.theta0_file": ["a.json"],
                      "controllers.adaptive_oft.preset_file": ["q.toml"],
                      "simulation.backend": ["auto"]}}
    resolve_relative_paths(data, tmp_path)
    assert data["simulation"] == {"theta0_file": str(tmp_path / "t.json"), "backend": "numpy"}
    assert data["controllers"][0]["preset_file"] == str(tmp_path / "p.toml")
    assert data["sweep"] == {"simulation.theta0_file": [str(tmp_path / "a.json")],
                             "controllers.adaptive_oft.preset_file": [str(tmp_path / "q.toml")],
                             "simulation.backend": ["auto"]}
