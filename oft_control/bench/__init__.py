"""The speed benchmark behind ``oft bench`` and ``scripts/bench.py`` (issue 6).

For `two_link`, `ur5` and `panda` with the adaptive OFT at a 1 ms RK4 step it measures the
wall time of a 20 s run (median of several repetitions), the real-time factor, µs per
controller + plant evaluation and where that time goes; the batched throughput; and the ratio
against a straightforward ``scipy.integrate.solve_ivp`` (RK45, rtol 1e-7) implementation of the
same closed loop on the closed-form two-link model, with the error between the two.

Nothing here is imported by the library core; times are printed, never asserted.

The modules: `single` (a run of one arm and a batch), `command` (the whole ``oft run`` in a
fresh process), `ivp` (the solve_ivp reference), `plants` (friction, MuJoCo), `online`
(`OnlineController.step` latency), `report` (`run_bench` and its table), `json_file`
(``--json``).
"""

from __future__ import annotations

from .command import COMMAND_STAGES, bench_command
from .ivp import bench_solve_ivp, two_link_closed_form
from .json_file import BENCH_FORMAT, check_json_target, save_json
from .online import ONLINE_MODES, bench_online, format_online
from .plants import bench_plants, format_plants
from .report import format_report, run_bench
from .single import ROBOTS, Setup, bench_batch, bench_single, make_setup

__all__ = ["BENCH_FORMAT", "COMMAND_STAGES", "ONLINE_MODES", "ROBOTS", "Setup", "bench_batch",
           "bench_command", "bench_online", "bench_plants", "bench_single", "bench_solve_ivp",
           "check_json_target", "format_online", "format_plants", "format_report", "make_setup",
           "run_bench", "save_json", "two_link_closed_form"]
