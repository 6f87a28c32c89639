"""Tests of ``oft bench`` (the figures are printed, never asserted)."""

from __future__ import annotations

import numpy as np

from oft_control.bench import bench_solve_ivp, two_link_closed_form
from oft_control.cli import main
from oft_control import load_robot


def test_bench_prints_the_table(capsys):
    """A tiny bench (two_link, 0.2 s, batch of 4 × 0.1 s in one process, 300 online ticks)
    prints the Markdown table with a row for two_link, the batched line, the plant row
    (friction, MuJoCo) and the three OnlineController.step latency rows."""
    code = main(["bench", "--robots", "two_link", "--duration", "0.2", "--reps", "1",
                 "--batch-size", "4", "--batch-duration", "0.1", "--workers", "1", "--no-ivp",
                 "--online-ticks", "300"])
    out = capsys.readouterr().out
    assert code == 0
    assert "| two_link | 2 | 5 |" in out and "batched: 4 two_link runs" in out
    assert "plants (compiled loop" in out and out.count("| two_link |") == 5
    assert "| two_link | 2 | 5 | precomputed | 300 |" in out


def test_bench_rejects_an_unknown_robot(capsys):
    assert main(["bench", "--robots", "two_link,kuka"]) == 2
    assert "oft bench: error: unknown bench robot(s) ['kuka']" in capsys.readouterr().err


def test_closed_form_model_of_the_reference_matches_pinocchio():
    """The solve_ivp reference's closed-form M and C·v + g equal Pinocchio's (CRBA, RNEA) on
    the two-link arm at random states (to 1e-10)."""
    robot = load_robot("two_link")
    theta = np.array([5 / 12 + 5 * 0.25, 2.5, 10 / 12 + 10 * 0.25 + 5, 10.0, 2.5])
    dyn = two_link_closed_form(theta)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q, v = rng.uniform(-3, 3, 2), rng.uniform(-2, 2, 2)
        m, rest = dyn(q, v)
        np.testing.assert_allclose(m, robot.mass_matrix(q), atol=1e-10)
        np.testing.assert_allclose(rest, robot.inverse_dynamics(q, v, np.zeros(2)), atol=1e-10)


def test_solve_ivp_reference_agrees_with_the_simulator():
    """Over 0.5 s the solve_ivp (RK45, rtol 1e-7) closed loop and our RK4 differ by < 1e-7 rad."""
    fig = bench_solve_ivp(0.5)
    assert fig["max_q_difference_rad"] < 1e-7 and fig["ours_error_rad"] < 1e-9


def test_whole_command_row_splits_the_process_time():
    """Figures checked: a 0.2 s `oft run --no-plots` in a fresh process has start-up + build +
    simulation + saving = its wall time (to the 0.01 s the stages are printed with, per stage),
    a CPU time > 0 and a real-time factor of 0.2 s / wall."""
    from oft_control.bench.command import _command_cells, bench_command

    c = bench_command("two_link", 0.2, 1)
    stages = c["startup_s"] + c["build_s"] + c["simulation_s"] + c["saving_s"]
    assert abs(stages - c["command_wall_s"]) <= 0.02 + 1e-9
    assert c["command_cpu_s"] > 0 and c["startup_s"] > 0
    assert c["command_rtf"] == 0.2 / c["command_wall_s"]
    assert _command_cells(c).count("|") == 1 and _command_cells(None) == "– | –"
