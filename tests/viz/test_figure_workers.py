"""The run figures drawn in forked workers are byte for byte those drawn in turn in one process
(`plots.save_figures`), and one drawn without savefig's layout pass is byte for byte matplotlib's
own `savefig`; a figure a worker fails is drawn by the parent; no worker outlives its use."""

import io
import os
import sys

import numpy as np
import pytest

from oft_control.viz import figure_workers, plots
from oft_control.viz.figure_workers import FigureWorkers, figure_weights, share_out

from viz.test_plots import _close, synthetic

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="the workers are forked (Linux)")


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


@pytest.fixture(scope="module")
def drawn_in_turn(tmp_path_factory):
    """A 2-joint, 36-parameter run (normalised parameter errors) and the bytes of its four
    figures drawn in turn by `save_figures`."""
    r = synthetic(n=2, p=36, duration=1.0)
    folder = tmp_path_factory.mktemp("in_turn")
    return r, {q.name: q.read_bytes() for q in plots.save_figures(r, folder)}


@pytest.mark.parametrize("count", [1, 2])
def test_workers_write_the_bytes_of_drawing_in_turn(tmp_path, drawn_in_turn, count):
    """All four PNG files from 1 or 2 workers equal those of `save_figures`, and the workers
    are reaped afterwards."""
    r, reference = drawn_in_turn
    with FigureWorkers(count) as workers:
        assert workers.count == count
        leader = workers._pid
        paths = workers.save(r, tmp_path)
    assert [q.name for q in paths] == list(plots.FIGURE_NAMES)
    for q in paths:
        assert q.read_bytes() == reference[q.name], q.name
    assert _gone(leader)          # and it reaped the follower it forked before exiting


@pytest.mark.parametrize("p, names", [(5, plots.FIGURE_NAMES), (36, ["parameters.png"]),
                                      (0, ["parameters.png"])])
def test_one_layout_pass_gives_the_bytes_of_savefig(tmp_path, p, names):
    """`save_figure` (layout run once, then one draw) writes exactly what ``fig.savefig(...,
    dpi=120)`` writes for the same figure: the four figures of a 5-parameter run, and the
    parameter figure's two other layouts (36 parameters; none)."""
    r = synthetic(n=2, p=p, duration=1.0)
    draws = dict(zip(plots.FIGURE_NAMES, (plots.plot_tracking, plots.plot_tracking_error,
                                          plots.plot_parameters, plots.plot_torques)))
    for name in names:
        fig = draws[name](r)
        buf = io.BytesIO()
        fig.savefig(buf, dpi=120)
        _close(fig)
        assert plots.save_figure(r, tmp_path, name).read_bytes() == buf.getvalue(), name


def test_a_figure_a_worker_fails_is_drawn_by_the_parent(tmp_path, monkeypatch, drawn_in_turn):
    """A worker that raises on torques.png (and so exits before its other figures) leaves them
    to the parent: all four files are still those of drawing in turn."""
    r, reference = drawn_in_turn
    parent, real = os.getpid(), plots.save_figure

    def failing_in_workers(result, folder, name):
        if os.getpid() != parent and name == "torques.png":
            raise RuntimeError("worker failure")
        return real(result, folder, name)

    monkeypatch.setattr(plots, "save_figure", failing_in_workers)
    with FigureWorkers(2) as workers:
        paths = workers.save(r, tmp_path)
    for q in paths:
        assert q.read_bytes() == reference[q.name], q.name


def test_unused_workers_are_stopped_and_reaped():
    """A leader never handed a result (the run failed before saving) is gone after close,
    and reaped (it forks no other worker before it has a result)."""
    workers = FigureWorkers(2)
    leader = workers._pid
    assert leader > 0
    workers.close()
    assert _gone(leader)
    with pytest.raises(ChildProcessError):
        os.waitpid(leader, 0)


@pytest.mark.parametrize("workers", [1, 2, 3, 4, 6])
@pytest.mark.parametrize("n, p", [(2, 5), (6, 36), (7, 0)])
def test_share_out_draws_every_figure_once_and_balances_the_work(workers, n, p):
    """Every figure lands in exactly one group, groups keep the figures' order, and no group
    weighs more than an even share plus the heaviest figure (greedy bound)."""
    names = list(plots.FIGURE_NAMES)
    weights = figure_weights(n, p)
    groups = share_out(names, workers, weights)
    assert sorted(m for g in groups for m in g) == sorted(names)
    assert len(groups) == min(workers, len(names))
    for g in groups:
        assert g == sorted(g, key=names.index)
    total = sum(weights[m] for m in names)
    assert max(sum(weights[m] for m in g) for g in groups) <= (total / len(groups)
                                                             + max(weights.values()))


def test_two_workers_split_the_measured_costs_evenly():
    """With the CPU seconds `scripts/bench_figures.py` measured (two-link: 0.38, 0.52, 0.75,
    0.31 s; UR5: 0.82, 0.69, 0.76, 0.88 s), the two shares differ by at most 0.25 s."""
    measured = {(2, 5): (0.38, 0.52, 0.75, 0.31), (6, 36): (0.82, 0.69, 0.76, 0.88)}
    for (n, p), seconds in measured.items():
        cost = dict(zip(plots.FIGURE_NAMES, seconds))
        a, b = share_out(list(plots.FIGURE_NAMES), 2, figure_weights(n, p))
        assert abs(sum(cost[m] for m in a) - sum(cost[m] for m in b)) <= 0.25, (n, p, a, b)


def test_no_workers_on_a_saturated_machine(monkeypatch):
    """With 2 other tasks running on 2 cores the default is to draw in this process; with 1
    (a core free) it is one worker per core."""
    monkeypatch.delenv("OFT_FIGURE_WORKERS", raising=False)
    monkeypatch.setattr(figure_workers, "usable_cores", lambda: 2)
    monkeypatch.setattr(figure_workers.threading, "active_count", lambda: 1)
    monkeypatch.setattr(figure_workers.sys, "platform", "linux")
    monkeypatch.setattr(figure_workers, "busy_cores", lambda: 2)
    assert figure_workers.default_workers() == 0
    monkeypatch.setattr(figure_workers, "busy_cores", lambda: 1)
    assert figure_workers.default_workers() == 2


def test_busy_cores_reads_the_running_tasks(monkeypatch, tmp_path):
    """`busy_cores` is the running count of /proc/loadavg less this process: "5/180" → 4."""
    real_open = open
    loadavg = tmp_path / "loadavg"
    loadavg.write_text("9.50 9.00 8.00 5/180 12345\n")
    monkeypatch.setattr("builtins.open", lambda path, *a, **k: real_open(
        loadavg if path == "/proc/loadavg" else path, *a, **k))
    assert figure_workers.busy_cores() == 4


@pytest.mark.parametrize("value, count", [("0", 0), ("3", 3), (" 1 ", 1)])
def test_the_environment_sets_the_number_of_workers(monkeypatch, value, count):
    """OFT_FIGURE_WORKERS overrides the load rule (here 9 tasks busy on 2 cores; no other
    thread, as in `oft run` — a test session may have left some)."""
    monkeypatch.setattr(figure_workers, "busy_cores", lambda: 9)
    monkeypatch.setattr(figure_workers.threading, "active_count", lambda: 1)
    monkeypatch.setenv("OFT_FIGURE_WORKERS", value)
    assert figure_workers.default_workers() == count


@pytest.mark.parametrize("value, message", [
    ("two", "OFT_FIGURE_WORKERS='two' is not a whole number; give 0"),
    ("9", "OFT_FIGURE_WORKERS=9 is out of range; give 0 (draw the figures in the oft process) "
          "up to 4"),
])
def test_a_bad_worker_count_is_a_clear_error(tmp_path, monkeypatch, capsys, value, message):
    """`oft run` refuses a bad OFT_FIGURE_WORKERS before building anything, naming it — also
    where other threads run (then it would draw in the parent anyway)."""
    from oft_control.cli import main

    monkeypatch.setenv("OFT_FIGURE_WORKERS", value)
    for threads in (1, 3):
        monkeypatch.setattr(figure_workers.threading, "active_count", lambda: threads)
        assert main(["run", "--duration", "0.01", "--out", str(tmp_path / "never")]) != 0
        assert message in capsys.readouterr().err
        assert not (tmp_path / "never").exists()


def test_oft_run_with_workers_writes_the_figures_of_its_result(tmp_path, monkeypatch, capsys):
    """`oft run` with two figure workers forced: its four PNG files are those `save_figures`
    draws from the saved result, and the manifest lists their digests."""
    import hashlib
    import json

    from oft_control.cli import main
    from oft_control.results.storage import load_result

    monkeypatch.setenv("OFT_FIGURE_WORKERS", "2")
    out = tmp_path / "run"
    assert main(["run", "--duration", "0.2", f"--out={out}"]) == 0
    capsys.readouterr()
    (tmp_path / "again").mkdir()
    again = plots.save_figures(load_result(out), tmp_path / "again")
    manifest = json.loads((out / "manifest.json").read_text())["files"]
    for path in again:
        data = (out / path.name).read_bytes()
        assert data == path.read_bytes(), path.name
        assert manifest[path.name]["sha256"] == hashlib.sha256(data).hexdigest()
    assert np.isfinite(json.loads((out / "summary.json").read_text())["final_error_rad"])
