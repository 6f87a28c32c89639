"""`oft identify` and `oft excite` from the command line: the files they write, what they
print, and bad input refused with exit status 2 and the line and column named."""

from __future__ import annotations

import json

import numpy as np

from oft_control.cli import main
from oft_control.identification.fourier import read_trajectory_csv
from oft_control.identification.log import write_log

from .conftest import synthetic_log, two_link_trajectory


def test_identify_writes_its_files(tmp_path, two_link, capsys):
    log = write_log(tmp_path / "arm.csv", synthetic_log(
        two_link, two_link_trajectory(), duration=4.0, rate=250.0, torque_noise=0.05))
    out = tmp_path / "out"
    assert main(["identify", str(log), "--robot", "two_link", "--armature", "--out",
                 str(out)]) == 0
    text = capsys.readouterr().out
    assert "held-out RMS torque error per joint" in text and "--theta0-file" in text
    assert "and to adapt them   --adapt-friction viscous+coulomb+rotor_inertia" in text
    for name in ("report.txt", "identification.json", "identified.urdf", "plant.toml",
                 "theta0.json", "torque_held_out.png"):
        assert (out / name).is_file(), name
    doc = json.loads((out / "identification.json").read_text())
    assert doc["joint_names"] == ["joint1", "joint2"]
    assert main(["identify", str(log), "--robot", "two_link", "--out", str(out)]) == 2
    assert "not an empty folder" in capsys.readouterr().err


def test_identify_refuses_a_bad_log_before_fitting(tmp_path, two_link, capsys):
    path = write_log(tmp_path / "arm.csv", synthetic_log(two_link, two_link_trajectory(),
                                                         duration=1.0, rate=100.0))
    lines = path.read_text().splitlines()
    lines[8] = lines[8].replace(lines[8].split(",")[2], "nan", 1)
    path.write_text("\n".join(lines) + "\n")
    assert main(["identify", str(path), "--robot", "two_link", "--out",
                 str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "line 9, column 'q_joint2'" in err and not (tmp_path / "o").exists()
    assert main(["identify", str(path), "--robot", "panda", "--out", str(tmp_path / "p")]) == 2
    assert "missing column(s)" in capsys.readouterr().err


def test_excite_writes_a_trajectory_csv(tmp_path, capsys):
    out = tmp_path / "e.csv"
    args = ["excite", "two_link", "--torque-limit", "400,80", "--harmonics", "3",
            "--iterations", "5", "--period", "4", "--duration", "2", "--rate", "100",
            "--out", str(out)]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "condition number" in text and "home trajectory" in text
    t, q = read_trajectory_csv(out, ["joint1", "joint2"])
    assert t.size == 201 and np.all(np.isfinite(q))
    assert main(args) == 2
    assert "exists" in capsys.readouterr().err
