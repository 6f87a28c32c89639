"""Experiment files, sweeps, seeded Monte Carlo, perturbations, resumability, Dask, CLI."""

from __future__ import annotations

import csv
import io
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from oft_control.cli import main
from oft_control.errors import ConfigError, OftError
from oft_control.experiments.build import build_experiment_run, validate_runs
from oft_control.experiments.spec import child_seed, expand_runs, load_experiment
from oft_control.experiments.runner import Progress, run_experiment
from oft_control.regressor.two_link import TwoLinkRegressor

ROOT = Path(__file__).resolve().parents[2]

SMALL = """
[experiment]
name = "small"
seed = 3

[simulation]
duration = {duration}
q0_offset = [0.05, 0.05]

[perturbation]
parameter_error_pct = 5.0

[monte_carlo]
runs = {runs}

[[controllers]]
name = "adaptive_oft"

[[controllers]]
name = "pd_fd_gravity"

[[controllers]]
name = "lf_adaptive_ofb"

[[controllers]]
name = "computed_torque_oracle"
"""


def write(tmp_path: Path, text: str, name: str = "exp.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted run of the 8-run experiment (1.5 s each): the truth for resumption."""
    tmp = tmp_path_factory.mktemp("reference")
    path = write(tmp, SMALL.format(duration=1.5, runs=2))
    report = run_experiment(path, output=tmp / "A", figures=False, progress=False)
    assert report.executed == 8 and not report.failed
    return path, tmp / "A"


def run_arrays(folder: Path) -> dict[str, dict[str, np.ndarray]]:
    out = {}
    for run in sorted((folder / "runs").iterdir()):
        if run.name.startswith("."):
            continue
        with np.load(run / "result.npz") as npz:
            out[run.name] = {k: np.array(npz[k]) for k in npz.files}
    return out


def index_rows(folder: Path) -> list[dict]:
    rows = list(csv.DictReader(io.StringIO((folder / "index.csv").read_text())))
    for r in rows:
        r.pop("wall_time_s")
    return rows


def assert_same_results(a: Path, b: Path) -> None:
    ra, rb = run_arrays(a), run_arrays(b)
    assert sorted(ra) == sorted(rb)
    for name in ra:
        for key in ra[name]:
            assert np.array_equal(ra[name][key], rb[name][key]), (name, key)
    assert index_rows(a) == index_rows(b)


# --- bad files fail before any run, naming the key ----------------------------------------------

BAD = [
    ("unknown top-level key", 'colour = "red"\n', "'colour'"),
    ("unknown nested key", "[simulation]\ndurration = 3.0\n", "simulation: unknown key 'durration'"),
    ("wrong type", '[simulation]\nduration = "3"\n', "simulation.duration: expected a number"),
    ("wrong list type", "[simulation]\nq0_offset = 0.1\n", "simulation.q0_offset: expected a list"),
    ("unknown controller", None, "controllers[1].name = 'pid': unknown controller"),
    ("unknown gain", None, "controllers[0].gains.k_p: unknown gain of adaptive_oft"),
    ("gains of the wrong length", None, "controllers[0].gains.k_stiffness = [1.0, 2.0, 3.0]: "
                                        "expected 2 values"),
    ("bad sweep key", None, "sweep key 'simulation.speed'"),
    ("sweep value of the wrong type", None, "simulation.duration: expected a number"),
    ("pd_fd needs no preset", None, "controllers[1].preset"),
    # MuJoCo compiles the body from the URDF: every run would fail at its first step
    ("a perturbed body on MuJoCo",
     "[sensor]\nsample_rate_hz = 1000\n[plant]\nengine = \"mujoco\"\n"
     "[perturbation]\nparameter_error_pct = 5\n[monte_carlo]\nruns = 2\n",
     "cannot carry a payload or perturbed inertias"),
]


def bad_text(case: str, fragment: str | None) -> str:
    base = "[simulation]\nduration = 0.5\n"
    ctrls = '[[controllers]]\nname = "adaptive_oft"\n'
    if fragment is not None:
        return fragment + ctrls if "[simulation]" in fragment else fragment + base + ctrls
    if case == "unknown controller":
        return base + ctrls + '[[controllers]]\nname = "pid"\n'
    if case == "unknown gain":
        return base + ctrls + "[controllers.gains]\nk_p = 3.0\n"
    if case == "gains of the wrong length":
        return base + ctrls + "[controllers.gains]\nk_stiffness = [1.0, 2.0, 3.0]\n"
    if case == "bad sweep key":
        return base + ctrls + '[sweep]\n"simulation.speed" = [1.0, 2.0]\n'
    if case == "sweep value of the wrong type":
        return base + ctrls + '[sweep]\n"simulation.duration" = [0.5, "long"]\n'
    if case == "pd_fd needs no preset":
        return base + ctrls + '[[controllers]]\nname = "pd_fd"\npreset = "seed"\n'
    raise AssertionError(case)


@pytest.mark.parametrize("case,fragment,message", BAD, ids=[b[0] for b in BAD])
def test_bad_file_fails_before_any_run_naming_the_key(tmp_path, case, fragment, message):
    path = write(tmp_path, bad_text(case, fragment))
    out = tmp_path / "out"
    with pytest.raises(ConfigError) as info:
        run_experiment(path, output=out, figures=False, progress=False)
    assert str(path) in str(info.value)
    assert message in str(info.value)
    assert not out.exists()


def test_cli_reports_a_bad_file_with_exit_status_2(tmp_path, capsys):
    path = write(tmp_path, bad_text("unknown controller", None))
    assert main(["experiment", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("oft experiment: error:") and "controllers[1].name" in err


def test_invalid_toml_and_missing_file_are_clear(tmp_path):
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_experiment(write(tmp_path, "[simulation\n"))
    with pytest.raises(ConfigError, match="cannot be read"):
        load_experiment(tmp_path / "nope.toml")


# --- resumability ---------------------------------------------------------------------------

def test_killed_experiment_resumes_to_the_uninterrupted_result(tmp_path, reference):
    """SIGKILL after ≥ 2 of 8 runs, re-run: identical arrays and index; then a re-run does no work."""
    path, folder_a = reference
    out = tmp_path / "B"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "oft_control.cli", "experiment", str(path),
                             "--out", str(out), "--no-plots", "--workers", "1"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def finished():
        runs = out / "runs"
        return [p for p in runs.iterdir() if not p.name.startswith(".")] if runs.is_dir() else []

    deadline = time.monotonic() + 120
    while len(finished()) < 2 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = len(finished())
    assert proc.returncode == -signal.SIGKILL and 2 <= done < 8, "the run was not killed mid-way"
    assert not (out / "comparison.md").exists()
    report = run_experiment(path, output=out, figures=False, progress=False)
    assert (report.executed, report.skipped) == (8 - done, done)
    assert not [p for p in (out / "runs").iterdir() if p.name.startswith(".")]
    assert_same_results(folder_a, out)
    again = run_experiment(path, output=out, figures=False, progress=False)
    assert (again.executed, again.skipped) == (0, 8)


def test_a_run_reruns_alone_identically(tmp_path, reference):
    """Run 5 alone (sample 1: child seed from its absolute index) equals run 5 of the whole."""
    path, folder_a = reference
    report = run_experiment(path, output=tmp_path / "C", only=[5], figures=False, progress=False)
    assert report.executed == 1
    alone, full = run_arrays(tmp_path / "C"), run_arrays(folder_a)
    (name,) = alone
    assert name == "00005-pd_fd_gravity"
    for key, value in alone[name].items():
        assert np.array_equal(value, full[name][key])


def test_edited_file_reruns_only_changed_runs(tmp_path):
    path = write(tmp_path, SMALL.format(duration=0.3, runs=1))
    out = tmp_path / "E"
    assert run_experiment(path, output=out, figures=False, progress=False).executed == 4
    path.write_text(SMALL.format(duration=0.3, runs=2))     # adds sample 1; sample 0 unchanged
    report = run_experiment(path, output=out, figures=False, progress=False)
    assert (report.executed, report.skipped) == (4, 4)


def test_dask_local_cluster_gives_the_local_result(tmp_path, reference):
    distributed = pytest.importorskip("distributed")
    path, folder_a = reference
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        report = run_experiment(path, output=tmp_path / "D", scheduler=cluster.scheduler_address,
                                figures=False, progress=False)
    assert report.executed == 8 and not report.failed
    assert_same_results(folder_a, tmp_path / "D")


def test_local_processes_give_the_serial_result(tmp_path, reference):
    path, folder_a = reference
    report = run_experiment(path, output=tmp_path / "P", workers=2, only=[0, 1, 2, 3],
                            figures=False, progress=False)
    assert report.executed == 4
    full = run_arrays(folder_a)
    for name, arrays in run_arrays(tmp_path / "P").items():
        for key, value in arrays.items():
            assert np.array_equal(value, full[name][key])


def test_refuses_an_output_folder_that_is_not_an_experiment(tmp_path, reference):
    path, _ = reference
    out = tmp_path / "busy"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError, match="not an experiment folder"):
        run_experiment(path, output=out, figures=False, progress=False)


# --- index, table, figures, sweeps ----------------------------------------------------------------

def test_sweep_grid_index_table_and_figures(tmp_path):
    text = """
[experiment]
name = "grid"
[simulation]
duration = 0.5
[[controllers]]
name = "adaptive_oft"
[[controllers]]
name = "pd_fd"
[sweep]
"controllers.adaptive_oft.gain_scale.adaptation_gain" = [1.0, 3.0]
"simulation.theta0_scale" = [0.5, 0.8]
"""
    path = write(tmp_path, text)
    report = run_experiment(path, output=tmp_path / "G", progress=False)
    assert report.executed == 8
    rows = list(csv.DictReader(io.StringIO((tmp_path / "G" / "index.csv").read_text())))
    assert {"controller", "final_error_rad", "simulation.theta0_scale"} <= set(rows[0])
    assert [r["controller"] for r in rows] == ["adaptive_oft", "pd_fd"] * 4
    assert [r["simulation.theta0_scale"] for r in rows[::2]] == ["0.5", "0.8", "0.5", "0.8"]
    # the grid values reached the controllers: Γ of point 2 is 3× that of point 0
    import json
    gam = [json.loads((tmp_path / "G" / "runs" / f"{i:05d}-adaptive_oft" / "summary.json")
                      .read_text())["config"]["controller"]["gains"]["adaptation_gain"]
           for i in (0, 4)]
    assert np.allclose(np.array(gam[1]), 3 * np.array(gam[0]))
    table = (tmp_path / "G" / "comparison.md").read_text()
    assert table.count("| adaptive_oft |") == 4 and table.count("| pd_fd |") == 4
    assert "final error (rad)" in table and "time clipped (s)" in table
    for name in ("error_envelopes.png", "torque_vs_limit.png", "theta_convergence.png"):
        assert (tmp_path / "G" / name).stat().st_size > 1000


# --- perturbations and seeds --------------------------------------------------------------------

def test_payload_changes_theta_by_the_closed_form(tmp_path):
    """A point mass m at the tip of link 2 adds m·(1, l1, l1², l1, 1) = (2, 2, 2, 2, 2) to θ."""
    text = SMALL.format(duration=0.5, runs=1).replace(
        "parameter_error_pct = 5.0", "payload_mass_kg = 2.0\npayload_com_m = [1.0, 0.0, 0.0]")
    spec = load_experiment(write(tmp_path, text))
    built = build_experiment_run(expand_runs(spec)[0], spec.source)
    reg = TwoLinkRegressor()
    delta = reg.true_parameters(built.plant.robot) - reg.true_parameters(built.nominal)
    assert np.allclose(delta, [2.0, 2.0, 2.0, 2.0, 2.0], atol=1e-12)
    # the controller's θ̂(0) is 0.8 θ_nominal: the payload is unknown to it
    assert np.allclose(built.controller.theta_initial, 0.8 * reg.true_parameters(built.nominal))


def test_parameter_errors_are_seeded_per_sample(tmp_path):
    """±5 %: masses within bounds; same sample → same plant for every controller; samples differ."""
    spec = load_experiment(write(tmp_path, SMALL.format(duration=0.5, runs=3)))
    runs = expand_runs(spec)
    masses = {}
    for r in runs:
        plant = build_experiment_run(r, spec.source).plant
        masses.setdefault(r.sample, []).append([plant.robot.model.inertias[j].mass for j in (1, 2)])
    for s, m in masses.items():
        m = np.array(m)
        assert np.all(m == m[0])
        assert np.all(np.abs(m[0] / [10.0, 5.0] - 1) <= 0.05)
    assert not np.allclose(masses[0][0], masses[1][0])
    assert runs[5].seed == child_seed(3, 1) == runs[4].seed != runs[0].seed


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_is_a_tqdm_bar_on_a_terminal():
    """On a terminal: tqdm's counter 1/2 and the last run id; silent when disabled."""
    tty = _Terminal()
    bar = Progress(2, stream=tty)
    bar.step("00000-run_a")
    bar.close()
    assert "1/2" in tty.getvalue() and "00000-run_a" in tty.getvalue()
    quiet = _Terminal()
    bar = Progress(2, enabled=False, stream=quiet)
    bar.step("x")
    bar.close()
    assert quiet.getvalue() == ""


def test_progress_in_a_log_shows_life_without_a_finished_run():
    """Not a terminal: a line at the start, one every interval (0.2 s) even while no run
    finishes, and a final line with runs done/total and the last run id."""
    log_file = io.StringIO()
    bar = Progress(4, stream=log_file, interval_s=0.2)
    assert log_file.getvalue() == "experiment: 0/4 runs done, 0 s elapsed\n"
    time.sleep(1.3)                       # no run finishes: the timer still writes
    ticks = log_file.getvalue().count("\n")
    assert 3 <= ticks <= 8, log_file.getvalue()
    bar.step("00000-adaptive_oft")
    bar.close()
    last = log_file.getvalue().splitlines()[-1]
    assert last.startswith("experiment: 1/4 runs done") and "ETA" in last
    assert last.endswith("last 00000-adaptive_oft")
    assert "\r" not in log_file.getvalue()


def test_cli_progress_lines_reach_a_log_file(tmp_path):
    """`oft experiment … 2> log` (not a terminal): the log names the runs done out of 2."""
    path = write(tmp_path, SMALL.format(duration=0.05, runs=1).replace(
        '[[controllers]]\nname = "lf_adaptive_ofb"\n', "").replace(
        '[[controllers]]\nname = "computed_torque_oracle"\n', ""))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-m", "oft_control.cli", "experiment", str(path),
                           "--out", str(tmp_path / "o"), "--no-plots"], env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    lines = [x for x in done.stderr.splitlines() if x.startswith("experiment: ")]
    assert lines[0].startswith("experiment: 0/2 runs done")
    assert lines[-1].startswith("experiment: 2/2 runs done")


# --- shipped files -----------------------------------------------------------------------------

def test_shipped_experiment_files_match_the_issue():
    files = {p.stem: load_experiment(p) for p in (ROOT / "experiments").glob("*.toml")}
    assert {"compare_two_link", "payload_ur5", "gain_sweep_two_link",
            "monte_carlo_two_link"} <= set(files)
    compare = files["compare_two_link"]
    assert {c.name for c in compare.controllers} == {
        "adaptive_oft", "oft_fixed_model", "lf_adaptive_ofb", "pd_fd", "pd_fd_gravity",
        "computed_torque_oracle", "slotine_li_oracle"}
    assert compare.sensor.sample_rate_hz == 1000 and compare.sensor.encoder_counts_per_rev == 2 ** 16
    assert compare.simulation.theta0_scale == 0.8 and compare.simulation.q0_offset == (0.2, 0.2)
    sweep = files["gain_sweep_two_link"].sweep
    assert {k.rsplit(".", 1)[-1] for k in sweep} == {"k_stiffness", "k_damping", "adaptation_gain"}
    mc = files["monte_carlo_two_link"]
    assert mc.monte_carlo.runs >= 100 and mc.perturbation.parameter_error_pct > 0
    assert mc.sensor.noise_std_rad > 0
    ur5 = files["payload_ur5"]
    assert ur5.robot.name == "ur5" and ur5.perturbation.payload_mass_kg == 2.0
    for arm in ("ur5", "panda"):          # the tuned presets' check: ≥ 20 members, θ̂(0) = 0
        tuned = files[f"monte_carlo_tuned_{arm}"]
        assert tuned.robot.name == arm and tuned.monte_carlo.runs >= 20
        assert tuned.simulation.theta0_scale == 0.0 and tuned.simulation.duration == 20.0
        assert tuned.sensor.sample_rate_hz == 1000 and tuned.sensor.encoder_counts_per_rev == 2 ** 16
        (c,) = tuned.controllers
        assert (ROOT / "experiments" / c.preset_file).resolve() == \
            (ROOT / "examples" / "presets" / f"{arm}_16bit.toml").resolve()


def test_the_panda_friction_preset_check_runs_on_its_plant():
    """monte_carlo_tuned_panda_friction: 20 runs (5 Coulomb × 4 armature levels) of the tuned
    preset on friction_panda's MuJoCo plant, θ̂(0) = 0, 20 s, 16-bit at 1 kHz; no inertia
    perturbation (MuJoCo compiles the URDF's)."""
    spec = load_experiment(ROOT / "experiments" / "monte_carlo_tuned_panda_friction.toml")
    assert spec.robot.name == "panda" and spec.plant.engine == "mujoco"
    assert len(expand_runs(spec)) == 20 and spec.perturbation.parameter_error_pct == 0
    assert spec.simulation.theta0_scale == 0.0 and spec.simulation.duration == 20.0
    assert spec.sensor.sample_rate_hz == 1000 and spec.sensor.encoder_counts_per_rev == 2 ** 16
    (c,) = spec.controllers
    assert c.adapt_friction == "viscous+coulomb+rotor_inertia"
    assert (ROOT / "experiments" / c.preset_file).resolve() == \
        (ROOT / "examples" / "presets" / "panda_friction_16bit.toml").resolve()


def test_payload_ur5_builds_when_the_ur5_loads():
    """Checked only where `load_robot('ur5')` works (the any-arm loader)."""
    from oft_control.model.catalog import load_robot
    try:
        load_robot("ur5")
    except OftError as exc:
        pytest.skip(f"UR5 not loadable in this build: {exc}")
    spec = load_experiment(ROOT / "experiments" / "payload_ur5.toml")
    runs = expand_runs(spec)
    try:
        validate_runs(spec, runs)
    except ConfigError as exc:
        if "sampled-data mode" in str(exc):
            pytest.skip(str(exc))
        raise
    built = build_experiment_run(runs[0], spec.source)
    pi_plant, pi_nom = built.plant.robot.standard_parameters(), built.nominal.standard_parameters()
    assert pi_plant[-10] - pi_nom[-10] == pytest.approx(2.0)


@pytest.mark.parametrize("name", ["compare_two_link", "payload_ur5", "gain_sweep_two_link",
                                  "monte_carlo_two_link"])
def test_scripts_are_equivalent_to_the_experiment_files(name):
    """scripts/<name>.py describes the same experiment as experiments/<name>.toml."""
    import importlib.util
    from oft_control.experiments.spec import parse_experiment
    spec_file = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec_file)
    spec_file.loader.exec_module(module)
    from_code = parse_experiment(module.EXPERIMENT, name)
    from_file = load_experiment(ROOT / "experiments" / f"{name}.toml")
    for section in ("robot", "trajectory", "simulation", "sensor", "perturbation", "controllers",
                    "sweep", "monte_carlo"):
        assert getattr(from_code, section) == getattr(from_file, section), section
    assert from_code.experiment.seed == from_file.experiment.seed


def test_review_validation_gaps(tmp_path):
    """A label that names a path, a negative seed and a sweep over experiment.* are refused."""
    import pytest as _pytest
    from oft_control.errors import ConfigError as _ConfigError
    from oft_control.experiments.spec import parse_experiment as _parse
    base = {"robot": {"name": "two_link"}, "simulation": {"duration": 1.0},
            "controllers": [{"name": "adaptive_oft"}]}
    with _pytest.raises(_ConfigError, match=r"controllers\[0\]\.label = '\.\./x'"):
        _parse({**base, "controllers": [{"name": "adaptive_oft", "label": "../x"}]}, "f.toml")
    with _pytest.raises(_ConfigError, match="experiment.seed = -1"):
        _parse({**base, "experiment": {"seed": -1}}, "f.toml")
    with _pytest.raises(_ConfigError, match="fixed for the whole experiment"):
        _parse({**base, "sweep": {"experiment.seed": [1, 2]}}, "f.toml")


def test_adding_samples_keeps_earlier_run_ids():
    """Going from 1 to 2 Monte Carlo samples on a 2-point sweep keeps the first runs' ids."""
    from oft_control.experiments.spec import expand_runs, parse_experiment as _parse
    doc = {"robot": {"name": "two_link"}, "simulation": {"duration": 1.0},
           "controllers": [{"name": "adaptive_oft"}],
           "sweep": {"simulation.theta0_scale": [0.5, 0.8]}}
    one = {r.run_id: r.digest() for r in expand_runs(_parse({**doc, "monte_carlo": {"runs": 1}}))}
    two = {r.run_id: r.digest() for r in expand_runs(_parse({**doc, "monte_carlo": {"runs": 2}}))}
    assert all(two[k] == v for k, v in one.items()) and len(two) == 4


def test_envelopes_keep_the_longer_runs_after_one_diverged(tmp_path):
    """One run that stopped at 0.5 s does not cut the 1 s envelope short (NaN-padded)."""
    from dataclasses import replace as _replace
    import matplotlib.pyplot as _plt
    from oft_control.viz.comparison import plot_error_envelopes
    from oft_control.results.storage import save_result as _save
    from oft_control.experiments.run_spec import RunSpec as _RunSpec, run as _run
    full = _run(_RunSpec(duration=1.0))
    k = len(full.t) // 2
    short = _replace(full, **{f: getattr(full, f)[:k] for f in (
        "t", "q", "v", "q_desired", "qd_desired", "tau_cmd", "tau_applied", "theta_hat",
        "filter_output", "controller_state")}, status="diverged")
    group = [{"folder": _save(full, tmp_path / "a")}, {"folder": _save(short, tmp_path / "b")}]
    fig = plot_error_envelopes({"adaptive_oft": group})
    line = fig.axes[0].get_lines()[0]
    assert line.get_xdata()[-1] == 1.0
    _plt.close(fig)
