"""The log format: a round trip, and every bad log refused with its line and column."""

from __future__ import annotations

import numpy as np
import pytest

from oft_control.errors import ConfigError
from oft_control.identification.log import read_log, write_log

from .conftest import synthetic_log, two_link_trajectory


@pytest.fixture()
def log_file(tmp_path, two_link):
    path = tmp_path / "log.csv"
    write_log(path, synthetic_log(two_link, two_link_trajectory(), duration=1.0, rate=100.0))
    return path


def _edit(path, line: int, text: str) -> None:
    lines = path.read_text().splitlines()
    lines[line - 1] = text
    path.write_text("\n".join(lines) + "\n")


def test_round_trip_keeps_the_numbers(log_file, two_link):
    """write_log → read_log gives the same samples to 10 significant digits."""
    original = synthetic_log(two_link, two_link_trajectory(), duration=1.0, rate=100.0)
    back = read_log(log_file, two_link.joint_names, two_link.position_limits)
    assert back.columns() == ["t", "q_joint1", "q_joint2", "tau_joint1", "tau_joint2"]
    np.testing.assert_allclose(back.q, original.q, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(back.tau, original.tau, rtol=1e-9, atol=1e-12)
    assert back.dq is None and back.num_samples == 100


def test_writing_never_overwrites(log_file, two_link):
    with pytest.raises(ConfigError, match="exists"):
        write_log(log_file, read_log(log_file, two_link.joint_names))


def test_another_arms_log_names_the_missing_columns(log_file):
    """A two-link log read for the Panda's joints: the missing columns and the log's joints."""
    with pytest.raises(ConfigError) as err:
        read_log(log_file, ["panda_joint1", "panda_joint2"])
    assert "q_panda_joint1" in str(err.value) and "['joint1', 'joint2']" in str(err.value)
    assert "line 1" in str(err.value)


def test_non_monotone_time_names_the_line(log_file, two_link):
    """Row 6 (line 7) gets the time of row 4: refused at line 7, column 't'."""
    lines = log_file.read_text().splitlines()
    fields = lines[6].split(",")
    fields[0] = lines[4].split(",")[0]
    _edit(log_file, 7, ",".join(fields))
    with pytest.raises(ConfigError, match=r"line 7, column 't'.*does not increase"):
        read_log(log_file, two_link.joint_names)


def test_nan_row_names_line_and_column(log_file, two_link):
    fields = log_file.read_text().splitlines()[10].split(",")
    fields[3] = "nan"
    _edit(log_file, 11, ",".join(fields))
    with pytest.raises(ConfigError, match=r"line 11, column 'tau_joint1'.*not finite"):
        read_log(log_file, two_link.joint_names)


def test_text_cell_and_short_row(log_file, two_link):
    fields = log_file.read_text().splitlines()[4].split(",")
    _edit(log_file, 5, ",".join(fields[:2] + ["abc"] + fields[3:]))
    with pytest.raises(ConfigError, match=r"line 5, column 'q_joint2': 'abc' is not a number"):
        read_log(log_file, two_link.joint_names)
    _edit(log_file, 5, ",".join(fields[:3]))
    with pytest.raises(ConfigError, match=r"line 5: 3 fields, the header has 5"):
        read_log(log_file, two_link.joint_names)


def test_a_10_gb_file_is_refused_before_reading(tmp_path, two_link):
    """A sparse 10 GB file (no disk used) is refused from its size alone."""
    path = tmp_path / "huge.csv"
    with path.open("wb") as fh:
        fh.truncate(10 * 1024 ** 3)
    with pytest.raises(ConfigError, match=r"10\.7 GB, more than the 2\.15 GB"):
        read_log(path, two_link.joint_names)


def test_positions_outside_the_limits(log_file, two_link):
    """q of 4 rad on a joint limited to ±π: refused as another arm's log, line named."""
    fields = log_file.read_text().splitlines()[2].split(",")
    fields[1] = "4.0"
    _edit(log_file, 3, ",".join(fields))
    with pytest.raises(ConfigError, match=r"line 3, column 'q_joint1': 4 rad is outside"):
        read_log(log_file, two_link.joint_names, two_link.position_limits)
