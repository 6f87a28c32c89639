"""Issue 17: sizes and rates bounded before anything is allocated, an actuator lag the RK4
step can integrate, and no settling time claimed for a run shorter than its window."""

from __future__ import annotations

import numpy as np
import pytest

from oft_control.cli import main
from oft_control.controllers import feasibility
from oft_control.errors import ConfigError
from oft_control.experiments import run_spec
from oft_control.experiments.run_spec import RunSpec, build_run, run
from oft_control.model.catalog import load_robot
from oft_control.model.plant_spec import PlantSpec
from oft_control.results.metrics import FINAL_WINDOW_S
from oft_control.simulation import SensorModel, SimulationOptions
from oft_control.trajectory import paper_trajectory


def _cli(argv, capsys):
    code = main(argv)
    err = capsys.readouterr()
    return code, err.out, err.err


@pytest.mark.parametrize("rate", [1e-20, 1e-320, 0.5])
def test_a_sample_period_longer_than_the_run_is_refused(rate):
    """1e-20 Hz (was OverflowError in kernels._buffer), a subnormal rate (period inf) and
    0.5 Hz for a 1 s run: ConfigError naming the rate and the least valid one (1 Hz)."""
    options = SimulationOptions(duration=1.0, sensor=SensorModel(sample_rate_hz=rate))
    with pytest.raises(ConfigError, match=r"longer than (the|any) run"):
        options.validated(2)


def test_cli_sample_rate_and_lag_are_one_line(tmp_path, capsys):
    """`oft run --sample-rate 1e-20` and `--actuator-lag 1e-12,1e-12`: exit 2, one line,
    nothing written."""
    for extra, named in ((["--sample-rate", "1e-20"], "give at least 1 Hz"),
                         (["--actuator-lag", "1e-12,1e-12"], "shorter than the RK4 step")):
        code, _, err = _cli(["run", "--duration", "1", "--no-plots", "--out",
                             str(tmp_path / "r"), *extra], capsys)
        assert code == 2 and named in err and err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == []


def test_a_lag_at_the_step_keeps_the_applied_torque_within_the_limit():
    """T_a = dt = 1 ms, q(0) off by (0.3, −0.3) rad, 0.5 s: joint 2's command exceeds 15 N·m (it is
    clipped), yet the applied torque, a first-order lag of sat(τ_cmd), never exceeds the
    limit; T_a = 1e-12 s (which used to diverge to 2.6e21 N·m) is refused."""
    spec = RunSpec(duration=0.5, q0_offset=(0.3, -0.3),
                   plant=PlantSpec(actuator_time_constant=(1e-3, 1e-3)))
    m = run(spec).metrics()
    assert m["status"] == "ok" and m["peak_torque_cmd_Nm"][1] > 15.0
    assert np.all(np.array(m["peak_torque_applied_Nm"]) <= np.array(m["torque_limit_Nm"])
                  * (1 + 1e-12))
    with pytest.raises(ConfigError, match=r"joint1 1e-12 s, joint2 1e-12 s"):
        build_run(RunSpec(duration=0.3, plant=PlantSpec(actuator_time_constant=(1e-12, 1e-12))))


def test_a_run_shorter_than_the_window_has_no_settling_time(tmp_path, capsys):
    """θ̂(0) = θ, so the error stays ≈ 8e-11 rad: a 1 s run (window 2 s) has no settling time
    (None, shown as n/a; it used to claim 0.000 s), a 2.5 s run settles at 0.0 s."""
    assert FINAL_WINDOW_S == 2.0
    assert run(RunSpec(duration=1.0, theta0_scale=1.0)).metrics()["settling_time_s"] is None
    assert run(RunSpec(duration=2.5, theta0_scale=1.0)).metrics()["settling_time_s"] == 0.0
    code, out, _ = _cli(["run", "--duration", "1", "--theta0-scale", "1", "--no-plots", "--out",
                         str(tmp_path / "r")], capsys)
    assert code == 0 and "n/a (the run is shorter than the 2 s window)" in out


def test_a_huge_duration_is_refused_before_the_feasibility_grid(monkeypatch):
    """--duration 100000 (1e8 steps): refused by the memory estimate (29 GiB > 4 GiB) before
    the feasibility check (which used to die with MemoryError) runs at all."""
    def never(*args, **kwargs):
        raise AssertionError("the feasibility grid was built")
    monkeypatch.setattr(run_spec, "check_feasibility", never)
    with pytest.raises(ConfigError, match=r"allocate ≈ .* GiB.*limit is 4 GiB"):
        build_run(RunSpec(duration=100_000.0))


def test_the_chunked_peak_equals_the_whole_grid(monkeypatch):
    """sup |τ_d| computed 7 samples at a time equals the max over the full required_torque
    grid of 1.5 s (1501 samples), joint by joint, exactly."""
    robot, trajectory = load_robot("two_link"), paper_trajectory("T1")
    whole = np.abs(feasibility.required_torque(robot, trajectory, 1.5)).max(axis=0)
    monkeypatch.setattr(feasibility, "PEAK_CHUNK", 7)
    assert np.array_equal(feasibility.peak_required_torque(robot, trajectory, 1.5), whole)


def test_the_chunked_friction_peaks_equal_the_whole_grid(monkeypatch):
    """sup |Y_c| of viscous + Coulomb columns on T1 over 1.5 s: 7 samples at a time equals the
    max over the columns evaluated on the whole linspace grid at once."""
    from oft_control.regressor import friction
    from oft_control.regressor.two_link import TwoLinkRegressor

    reg = friction.FrictionAwareRegressor(TwoLinkRegressor(), viscous=True, coulomb=True)
    trajectory = paper_trajectory("T1")
    s = trajectory.evaluate(np.linspace(0.0, 1.5, 1501))
    cols = reg.friction_columns(s.qd, s.qdd)
    n = reg.num_joints
    whole = np.abs(cols[:, np.arange(n)[None, :],
                        np.arange(cols.shape[-1]).reshape(-1, n)]).max(axis=0)
    monkeypatch.setattr(friction, "CHUNK", 7)
    assert np.array_equal(friction.friction_column_peaks(reg, trajectory, 1.5), whole)


def test_the_mujoco_loop_checks_memory_before_allocating():
    """The MuJoCo loop, like the Pinocchio one, refuses 1e8 steps (10⁵ s at 1 kHz) with the
    memory figure instead of allocating the reference grid."""
    pytest.importorskip("mujoco")
    from oft_control.simulation.loop_mujoco import simulate_mujoco

    built = build_run(RunSpec(duration=1.0, sensor=SensorModel(sample_rate_hz=1000.0),
                              plant=PlantSpec(engine="mujoco")))
    options = SimulationOptions(duration=100_000.0, sensor=SensorModel(sample_rate_hz=1000.0))
    with pytest.raises(ConfigError, match=r"allocate ≈ .* GiB"):
        simulate_mujoco(built.plant, built.controller, options)
