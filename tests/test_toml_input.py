"""The one TOML reader (`oft_control.toml_input`) and every place that reads a TOML file:
FIFOs, devices, folders, huge and deeply nested files and bad `[tuned_for]` values end in one
`ConfigError` naming the file — never a hang, a MemoryError or a RecursionError."""

import contextlib
import os
import signal
from pathlib import Path

import pytest

from oft_control.cli import main
from oft_control.controllers import load_preset_file
from oft_control.controllers.preset_files import PresetFile, preset_from_document
from oft_control.errors import ConfigError
from oft_control.toml_input import MAX_BYTES, MAX_DEPTH, parse_toml, read_toml

PRESET = ('[preset]\nname = "p"\ncontroller = "adaptive_oft"\n\n[tuned_for]\n{tuned}\n\n'
          '[gains]\nk_damping = 10.0\nk_stiffness = 10.0\nsigma = 10.0\nfilter_pole = 30.0\n'
          'filter_gain = 90.0\nadaptation_gain = 1.0\nxi = 0.2\n')


@contextlib.contextmanager
def deadline(seconds: int = 20):
    """Fail (instead of hanging the suite) if the block blocks longer than `seconds`."""
    def expire(signum, frame):
        raise AssertionError(f"blocked for more than {seconds} s")
    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


@pytest.fixture
def fifo(tmp_path):
    path = tmp_path / "fifo.toml"
    os.mkfifo(path)
    return path


def test_a_fifo_without_a_writer_is_refused_at_once(fifo):
    """A FIFO nobody writes to would block `open` forever: refused as a named pipe."""
    with deadline(), pytest.raises(ConfigError, match=r"is a named pipe \(FIFO\), not a "
                                                       r"regular file") as err:
        read_toml(fifo, "preset file")
    assert str(fifo) in str(err.value)


@pytest.mark.parametrize("path, kind", [("/dev/zero", "a character device"),
                                        ("/dev/null", "a character device")])
def test_devices_are_refused_not_read(path, kind):
    """/dev/zero would be read until MemoryError: refused before one byte is read."""
    with deadline(), pytest.raises(ConfigError, match=f"{path}' is {kind}"):
        read_toml(path, "preset file")


def test_a_folder_a_missing_file_and_a_huge_file_are_refused(tmp_path):
    with pytest.raises(ConfigError, match="is a folder"):
        read_toml(tmp_path, "experiment file")
    with pytest.raises(ConfigError, match="cannot be read: No such file"):
        read_toml(tmp_path / "none.toml", "experiment file")
    big = tmp_path / "big.toml"
    big.write_bytes(b"# " + b"x" * MAX_BYTES + b"\n")
    with pytest.raises(ConfigError, match=f"larger than {MAX_BYTES} bytes"):
        read_toml(big, "experiment file")


@pytest.mark.parametrize("text", [
    "a = " + "[" * 50_000 + "]" * 50_000,                       # RecursionError in tomllib
    "a = " + "{b = " * 50_000 + "1" + "}" * 50_000,
    "[" + ".".join(["t"] * 50_000) + "]",                        # refused before parsing
    "[" + ".".join(["t"] * 200) + "]",                           # parses, 200 deep
    "a = " + "[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1),      # just over the cap
])
def test_deep_nesting_is_refused(text):
    with pytest.raises(ConfigError, match=f"nested deeper than {MAX_DEPTH} levels"):
        parse_toml(text, "x.toml")


def test_nesting_up_to_the_cap_is_read():
    """MAX_DEPTH − 1 nested arrays inside the document table: MAX_DEPTH levels, accepted."""
    n = MAX_DEPTH - 1
    assert parse_toml("a = " + "[" * n + "1" + "]" * n, "x.toml")["a"] is not None


def test_not_utf8_is_refused_with_the_byte(tmp_path):
    path = tmp_path / "latin.toml"
    path.write_bytes(b'name = "caf\xe9"\n')
    with pytest.raises(ConfigError, match="byte 11 is not UTF-8"):
        read_toml(path, "preset file")


@pytest.mark.parametrize("tuned", ["", 'robot = "ur5"', "theta0_scale = 0.0"])
def test_valid_tuned_for_tables_read(tmp_path, tuned):
    path = tmp_path / "p.toml"
    path.write_text(PRESET.format(tuned=tuned))
    assert load_preset_file(path).gains["xi"] == 0.2


@pytest.mark.parametrize("document, message", [
    ("tuned_for = 5", "tuned_for = 5: expected a table"),
    ('tuned_for = "ab"', "tuned_for = 'ab': expected a table"),
    ("[tuned_for]\ntheta0_scale = \"x\"", "tuned_for.theta0_scale = 'x': expected a finite number"),
    ("[tuned_for]\nrobot = 5", "tuned_for.robot = 5: expected a string"),
    ("[tuned_for]\ntorque_limit = [1, \"a\"]", "expected a list of finite numbers"),
])
def test_bad_tuned_for_values_are_refused_naming_the_key(tmp_path, document, message):
    """`tuned_for = 5` was a TypeError and `tuned_for = "ab"` a ValueError."""
    path = tmp_path / "p.toml"
    head = PRESET.format(tuned="").replace("[tuned_for]\n\n\n", "")
    path.write_text(document + "\n" + head if document.startswith("tuned_for") else
                    head.replace("[gains]", document + "\n\n[gains]"))
    with pytest.raises(ConfigError, match=message.replace("[", r"\[")) as err:
        load_preset_file(path)
    assert str(path) in str(err.value)


def test_control_characters_and_surrogates_round_trip():
    """A robot file 'we\\x1bird.urdf' (and a non-UTF-8 name) is written so that the reader
    reads back the same strings (a lone surrogate as its \\udcXX text)."""
    preset = PresetFile(name="p", controller="adaptive_oft", gains={"xi": 0.2},
                        tuned_for={"robot": "we\x1bird\x00\x7f\n\t\"q\\.urdf"},
                        command="oft tune we\x1bird.urdf --out caf\udce9.toml")
    back = preset_from_document(parse_toml(preset.to_toml(), "p.toml"), Path("p.toml"))
    assert back.tuned_for == preset.tuned_for
    assert back.command == "oft tune we\x1bird.urdf --out caf\\udce9.toml"


def test_theta0_convention_warns_only_when_the_run_starts_farther_from_theta():
    """Tuned from θ̂(0) = 0 (|1 − 0| = 1): 0.8 and 1.5 start closer, no warning; tuned from
    0.8 (|1 − 0.8| = 0.2): 0 starts farther, a warning naming both."""
    zero = PresetFile("p", "adaptive_oft", {}, tuned_for={"theta0_scale": 0.0})
    assert zero.mismatches({"theta0_scale": 0.8}) == []
    assert zero.mismatches({"theta0_scale": 1.5}) == []
    assert zero.mismatches({"theta0_scale": 2.5}) != []
    close = PresetFile("p", "adaptive_oft", {}, tuned_for={"theta0_scale": 0.8})
    assert close.mismatches({"theta0_scale": 0.0}) == [
        "theta0_scale: tuned from θ̂(0) = 0.8·θ, used from 0.0·θ (farther from θ)"]


def test_every_toml_entry_point_refuses_a_fifo(fifo, tmp_path, capsys):
    """--preset-file, --verify, [[controllers]] preset_file and the experiment file itself:
    exit 2 at once with the FIFO named, nothing written."""
    from oft_control.experiments.spec import expand_runs, load_experiment

    with deadline():
        assert main(["run", "--preset-file", str(fifo), "--out", str(tmp_path / "r")]) == 2
        assert "named pipe (FIFO)" in capsys.readouterr().err
        assert main(["tune", "two_link", "--verify", str(fifo), "--monte-carlo", "1",
                     "--duration", "1", "--no-progress"]) == 2
        assert "named pipe (FIFO)" in capsys.readouterr().err
        assert main(["experiment", str(fifo)]) == 2
        assert "named pipe (FIFO)" in capsys.readouterr().err
        exp = tmp_path / "exp.toml"
        exp.write_text('[experiment]\nname = "e"\n\n[[controllers]]\nname = "adaptive_oft"\n'
                       f'preset_file = "{fifo.name}"\n')
        with pytest.raises(ConfigError, match="named pipe"):
            expand_runs(load_experiment(exp))
    assert not (tmp_path / "r").exists()
