"""An experiment folder is never corrupted: ownership, locking, run digests that cover the
robot's files, figures from result.npz, limits on runs and memory, workers that die with
their parent, and names that stay folder names."""

from __future__ import annotations

import csv
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from oft_control.cli import main
from oft_control.errors import ConfigError
from oft_control.experiments.spec import MAX_RUNS, expand_runs, load_experiment, parse_experiment
from oft_control.experiments.runner import run_experiment
from oft_control.results.provenance import package_version, robot_files_digest
from oft_control.results.storage import compute_metrics, load_result

ROOT = Path(__file__).resolve().parents[2]

TWO = """
[experiment]
name = "{name}"
[robot]
name = "{robot}"
[simulation]
duration = 0.05
q0_offset = [0.05, 0.05]
[[controllers]]
name = "adaptive_oft"
label = "{label}"
[[controllers]]
name = "pd_fd_gravity"
label = "{label}_pd"
"""


def experiment(tmp_path: Path, name: str = "a", label: str = "oft", robot: str = "two_link",
               file: str | None = None) -> Path:
    path = tmp_path / (file or f"{name}.toml")
    path.write_text(TWO.format(name=name, label=label, robot=robot))
    return path


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under `folder` (relative path → bytes), the lock file left out."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != ".oft-lock"}


def index(folder: Path) -> list[dict]:
    return list(csv.DictReader(io.StringIO((folder / "index.csv").read_text())))


def run(path: Path, out: Path, **kw):
    return run_experiment(path, output=out, figures=False, progress=False, **kw)


# --- 1. a folder belongs to one experiment ---------------------------------------------------

def test_another_experiment_cannot_take_over_a_folder(tmp_path, capsys):
    """Experiment b on a's folder: exit 2, the message names both, every file byte-identical."""
    out = tmp_path / "out"
    assert run(experiment(tmp_path, "a"), out).executed == 2
    before = snapshot(out)
    other = experiment(tmp_path, "b", label="other")
    assert main(["experiment", str(other), "--out", str(out), "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert "belongs to another experiment" in err and "'a' there, 'b' here" in err
    assert "--force" in err and "--out" in err
    assert snapshot(out) == before


def test_force_adopts_a_folder_and_keeps_the_other_runs(tmp_path):
    """--force: b's 2 runs are added, a's 2 run folders stay byte-identical, index lists b's."""
    out = tmp_path / "out"
    run(experiment(tmp_path, "a"), out)
    before = {k: v for k, v in snapshot(out).items() if k.startswith("runs/")}
    report = run(experiment(tmp_path, "b", label="other"), out, force=True)
    assert report.executed == 2
    after = snapshot(out)
    assert all(after[k] == v for k, v in before.items())
    assert [r["label"] for r in index(out)] == ["other", "other_pd"]


# --- 2. one process per folder ----------------------------------------------------------------

def test_a_second_process_is_refused_and_touches_nothing(tmp_path):
    """While another process holds the folder, run_experiment refuses naming its PID; the
    holder's in-progress temporary folder survives."""
    path, out = experiment(tmp_path, "a"), tmp_path / "out"
    run(path, out)
    partial = out / "runs" / ".00000-oft.partial-inprogress"
    partial.mkdir()
    (partial / "result.npz").write_bytes(b"half")
    before = snapshot(out)
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time\nfrom oft_control.experiments.folder import "
         "ExperimentLock\nExperimentLock(sys.argv[1]).__enter__()\nprint('locked', flush=True)"
         "\ntime.sleep(120)", str(out)], env={**os.environ, "PYTHONPATH": str(ROOT)},
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(ConfigError, match=f"in use by another oft experiment "
                                              f"\\(PID {holder.pid}\\)"):
            run(path, out)
    finally:
        holder.kill()
        holder.wait()
    assert snapshot(out) == before


# --- 3, 4. the digest covers the robot's files; URDF paths are relative to the file -----------

def test_editing_the_urdf_makes_earlier_runs_stale(tmp_path, monkeypatch):
    """A relative URDF path in the file is found from another working directory; after a link
    mass changes 10 → 11 kg both runs are redone and the index holds only new-arm runs."""
    (tmp_path / "arms").mkdir()
    urdf = tmp_path / "arms" / "arm.urdf"
    urdf.write_text((ROOT / "urdf" / "two_link.urdf").read_text())
    path = experiment(tmp_path, "a", robot="arms/arm.urdf")
    path.write_text(path.read_text().replace('name = "arms/arm.urdf"', 'name = "arms/arm.urdf"'
                                             '\ntorque_limit = [300.0, 100.0]'))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    runs = expand_runs(load_experiment(path))
    assert runs[0].document["robot"]["name"] == str(urdf)
    assert runs[0].inputs["package_version"] == package_version()
    out = tmp_path / "out"
    assert run(path, out).executed == 2
    assert run(path, out).executed == 0
    urdf.write_text(urdf.read_text().replace('<mass value="10"/>', '<mass value="11"/>', 1))
    report = run(path, out)
    assert (report.executed, report.skipped) == (2, 0)
    recorded = [json.loads((out / "runs" / r["run_id"] / "summary.json").read_text())
                ["config"]["robot"]["files_digest"] for r in index(out)]
    assert recorded == [robot_files_digest(urdf)] * 2


def test_robot_names_stay_names(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    spec = load_experiment(experiment(tmp_path, "a", robot="two_link"))
    assert spec.robot.name == "two_link"


# --- 5. figures come from result.npz ------------------------------------------------------------

def test_a_hand_edited_summary_is_redone_not_reported(tmp_path):
    """final_error_rad set to 1e-9 by hand: the run is redone and the index holds the value
    compute_metrics gives on its result.npz."""
    path, out = experiment(tmp_path, "a"), tmp_path / "out"
    run(path, out)
    folder = out / "runs" / "00000-oft"
    summary = json.loads((folder / "summary.json").read_text())
    truth = compute_metrics(load_result(folder))["final_error_rad"]
    assert truth > 1e-6
    summary["final_error_rad"] = 1e-9
    (folder / "summary.json").write_text(json.dumps(summary))
    report = run(path, out)
    assert (report.executed, report.skipped) == (1, 1)
    row = index(out)[0]
    assert float(row["final_error_rad"]) == pytest.approx(truth, rel=1e-12)
    assert "1e-09" not in (out / "comparison.md").read_text()


def test_a_run_killed_mid_save_gets_its_earlier_result_back(tmp_path):
    """A save killed between its two renames leaves the only complete copy of a run's earlier
    result in ``.NAME.old-…`` (dead PID): the next run of the experiment puts it back and skips
    the run (executed 0, skipped 2) instead of deleting it and running it again."""
    from oft_control.results import atomic

    path, out = experiment(tmp_path, "a"), tmp_path / "out"
    run(path, out)
    folder = out / "runs" / "00000-oft"
    before = snapshot(folder)
    dead = int(subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                              capture_output=True, text=True, check=True).stdout)
    aside = folder.parent / atomic.hidden_name(folder.name, "old").replace(f"-{os.getpid()}-",
                                                                          f"-{dead}-")
    os.rename(folder, aside)
    report = run(path, out)
    assert (report.executed, report.skipped) == (0, 2)
    assert snapshot(folder) == before and not aside.exists()


# --- 6. memory ------------------------------------------------------------------------------------

def test_absurd_sensor_and_simulation_values_are_refused_before_running(tmp_path, capsys):
    base = TWO.format(name="a", label="oft", robot="two_link")
    delay = tmp_path / "delay.toml"
    delay.write_text(base + "[sensor]\nsample_rate_hz = 1000.0\ndelay_samples = 1000000000\n")
    assert main(["experiment", str(delay), "--list"]) == 2
    err = capsys.readouterr().err
    assert "sensor.delay_samples = 1000000000" in err and "at most 50" in err
    long = tmp_path / "long.toml"
    long.write_text(base.replace("duration = 0.05", "duration = 1e6"))
    with pytest.raises(ConfigError, match=r"long.toml: simulation: this run would allocate ≈ "
                                          r"[\d.]+ GiB .*the limit is 4 GiB"):
        load_experiment(long)


def test_a_run_out_of_memory_fails_alone(tmp_path, monkeypatch):
    """A MemoryError in one run marks it failed; the other run is written."""
    import oft_control.experiments.runner as experiments
    real = experiments.simulate_on

    def simulate_on(plant, controller, options, **kwargs):
        if kwargs["config"]["experiment_run"]["label"] == "oft":
            raise MemoryError("Unable to allocate 7.45 GiB")
        return real(plant, controller, options, **kwargs)
    monkeypatch.setattr(experiments, "simulate_on", simulate_on)
    out = tmp_path / "out"
    report = run(experiment(tmp_path, "a"), out)
    assert report.executed == 1
    assert report.failed == [("00000-oft", "Unable to allocate 7.45 GiB")]
    assert [r["run_id"] for r in index(out)] == ["00001-oft_pd"]


# --- 7. run counts ------------------------------------------------------------------------------

def test_huge_experiments_are_counted_not_expanded():
    """1000 × 1000 sweep × 2 controllers and 10⁹ Monte Carlo samples: refused in < 5 s."""
    base = {"simulation": {"duration": 0.05}, "controllers": [{"name": "adaptive_oft"},
                                                              {"name": "pd_fd"}]}
    start = time.perf_counter()
    grid = {**base, "sweep": {"simulation.theta0_scale": [0.5] * 1000,
                              "simulation.q0_offset": [[0.1, 0.1]] * 1000}}
    with pytest.raises(ConfigError, match=f"2,000,000 runs \\(1000 × 1000 sweep points × 1 "
                                          f"monte_carlo.runs × 2 controllers\\); at most "
                                          f"{MAX_RUNS:,}"):
        parse_experiment(grid, "grid.toml")
    with pytest.raises(ConfigError, match="2,000,000,000 runs"):
        parse_experiment({**base, "monte_carlo": {"runs": 1_000_000_000}}, "mc.toml")
    assert time.perf_counter() - start < 5


def test_what_is_common_to_all_points_is_validated_once(monkeypatch):
    """A 40-point gain sweep × 2 controllers: 80 controllers are built and checked, the robot,
    trajectory and feasibility (one RunSpec) once."""
    import oft_control.experiments.build as build
    calls = []
    real = build.build_run
    monkeypatch.setattr(build, "build_run", lambda spec: calls.append(spec) or real(spec))
    built = []
    real_run = build.build_experiment_run
    monkeypatch.setattr(build, "build_experiment_run",
                        lambda *a: built.append(a[0].run_id) or real_run(*a))
    spec = parse_experiment({"simulation": {"duration": 0.05},
                             "controllers": [{"name": "adaptive_oft"}, {"name": "pd_fd"}],
                             "sweep": {"controllers.adaptive_oft.gain_scale.adaptation_gain":
                                       [1.0 + i for i in range(40)]}}, "g.toml")
    build.validate_runs(spec, expand_runs(spec))
    assert len(built) == 80 and len(calls) == 1


# --- 8. workers die with their parent ------------------------------------------------------------

def _children(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    try:
        return (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_killing_the_experiment_ends_its_workers(tmp_path, sig):
    """Kill `oft experiment --workers 2` once both workers exist: none survives 20 s later.

    A worker still importing oft_control (a few seconds on a loaded machine) ends when its
    initializer runs; a SIGTERMed parent terminates its workers itself."""
    path = tmp_path / "long.toml"
    path.write_text(TWO.format(name="a", label="oft", robot="two_link").replace(
        "duration = 0.05", "duration = 60.0"))
    proc = subprocess.Popen([sys.executable, "-m", "oft_control.cli", "experiment", str(path),
                             "--out", str(tmp_path / "out"), "--workers", "2", "--no-plots"],
                            env={**os.environ, "PYTHONPATH": str(ROOT)},
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    kids: list[int] = []
    while time.monotonic() < deadline and proc.poll() is None:
        kids = _children(proc.pid)
        if len(kids) >= 3:                 # two workers and the resource tracker
            break
        time.sleep(0.1)
    assert len(kids) >= 3, f"workers did not start: {kids}"
    time.sleep(1.0)                        # the workers are running their initializer/runs
    kids = _children(proc.pid)
    proc.send_signal(sig)
    proc.wait()
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and any(_alive(k) for k in kids):
        time.sleep(0.1)
    assert [k for k in kids if _alive(k)] == []


# --- 9. names ---------------------------------------------------------------------------------------

def test_names_that_are_not_folder_names_are_refused():
    base = {"controllers": [{"name": "adaptive_oft"}]}
    with pytest.raises(ConfigError, match=r"f.toml: experiment.name = '\.\./\.\./x': expected a "
                                          r"plain folder name"):
        parse_experiment({**base, "experiment": {"name": "../../x"}}, "f.toml")
    with pytest.raises(ConfigError, match=r"controllers\[0\]\.label = 'aaa.*': expected at most "
                                          r"64 letters"):
        parse_experiment({"controllers": [{"name": "adaptive_oft", "label": "a" * 300}]},
                         "f.toml")
    parse_experiment({"controllers": [{"name": "adaptive_oft", "label": "a" * 64}]}, "f.toml")


def test_relabelled_controllers_leave_old_runs_alone_and_out_of_the_index(tmp_path):
    """Relabel oft → oft2: the old run folders stay byte-identical, the index and the table
    list only the current labels."""
    out = tmp_path / "out"
    run(experiment(tmp_path, "a", file="exp.toml"), out)
    old = {k: v for k, v in snapshot(out).items() if k.startswith("runs/00000-oft/")}
    report = run(experiment(tmp_path, "a", label="oft2", file="exp.toml"), out)
    assert report.executed == 2
    assert all(snapshot(out)[k] == v for k, v in old.items()) and old
    assert [r["label"] for r in index(out)] == ["oft2", "oft2_pd"]
    table = (out / "comparison.md").read_text()
    assert "| oft2 |" in table and "| oft |" not in table and "| oft_pd |" not in table


def test_binary_and_unreadable_experiment_files_are_one_clear_line(tmp_path, capsys):
    binary = tmp_path / "exp.toml"
    binary.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff")
    assert main(["experiment", str(binary), "--list"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a TOML text file (byte 0 is not UTF-8)" in err
    folder = tmp_path / "dir.toml"
    folder.mkdir()
    assert main(["experiment", str(folder), "--list"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is a folder, not a regular file" in err
