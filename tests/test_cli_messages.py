"""Messages for the command line (issue 20): errors name the flag to change, the first compile
of the kernels is announced, and the library's names are kept for Python and TOML users."""

from __future__ import annotations

from oft_control.cli import main
from oft_control.cli.args import flag_hint
from oft_control.simulation.warm import cache_is_cold


def test_flag_hint_adds_the_flags_the_command_has():
    """A message naming sample_rate_hz and delay_samples gets --sample-rate, --delay-samples
    when the command has them; no flag it lacks, none twice, none already in the message."""
    msg = "delay_samples needs sample_rate_hz (a delay counts whole samples)"
    assert flag_hint(msg, {"--sample-rate", "--delay-samples"}) == \
        " (command line: --sample-rate, --delay-samples)"
    assert flag_hint(msg, {"--out"}) == ""
    assert flag_hint("give --sample-rate 1000 (sample_rate_hz)", {"--sample-rate"}) == ""
    assert flag_hint("gain k_damping = [1, 2, 3] needs 2 values", {"--gain"}) == \
        " (command line: --gain k_damping=…)"


def test_oft_run_errors_name_the_flag(capsys, tmp_path):
    """`oft run --delay-samples 2` (no rate) and `oft run --plant mujoco` (continuous time):
    exit 2, and the message names --sample-rate (before any robot is loaded)."""
    assert main(["run", "--delay-samples", "2", "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert "--sample-rate" in err and "--delay-samples" in err
    assert main(["run", "--plant", "mujoco", "--out", str(tmp_path / "b")]) == 2
    assert "--sample-rate 1000" in capsys.readouterr().err


def test_a_cold_kernel_cache_is_detected(tmp_path, monkeypatch):
    """An empty NUMBA_CACHE_DIR is cold; one holding a kernels index is warm."""
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    assert cache_is_cold()
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "steps._stage-420.py311.nbi").write_bytes(b"")
    assert not cache_is_cold()


def test_one_wall_time(capsys, tmp_path):
    """The printout's simulation stage is summary.json's wall_time_s (to the printed 0.01 s)."""
    import json
    import re

    assert main(["run", "--duration", "0.2", "--no-plots", "--out", str(tmp_path / "r")]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("wall time"))
    printed = float(re.search(r"simulation ([0-9.]+)", line).group(1))
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert printed == round(summary["wall_time_s"], 2)
