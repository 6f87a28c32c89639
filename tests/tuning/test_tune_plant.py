"""`oft tune` on the whole plant: the Monte Carlo members are draws of the run's plant (its
friction, armature and lag kept, their levels drawn within the stated ranges), the plant and
the ranges are part of the study's fingerprint and of the preset's [tuned_for], bad ranges and
plant options are refused before any simulation, and a Dask scheduler gives the study local
workers give."""

import math

import numpy as np
import pytest

from oft_control.cli import main
from oft_control.controllers.preset_files import PresetFile, plant_record
from oft_control.errors import ConfigError
from oft_control.experiments.run_spec import RunSpec, build_run, preset_context
from oft_control.model.plant_spec import PlantSpec
from oft_control.simulation import SensorModel
from oft_control.tuning import objective
from oft_control.tuning.monte_carlo import PlantUncertainty, monte_carlo_members
from oft_control.tuning.study import TuneRequest, prepare, run_study

SENSOR = SensorModel(1000.0, 65536)
PLANT = PlantSpec(friction_terms="viscous+coulomb",
                  friction_coefficients={"viscous": [2.0, 0.2], "coulomb": [7.0, 1.7]},
                  armature=(0.05, 0.01), actuator_time_constant=(0.002, 0.002))
SPEC = RunSpec(theta0_scale=0.0, duration=2.0, sensor=SENSOR, plant=PLANT)


@pytest.fixture(scope="module")
def built():
    return build_run(SPEC)


def test_members_are_draws_of_the_plant_within_the_ranges(built):
    """Members m ≥ 1 keep the plant's friction model and actuator lag (as_plant dropped them);
    each friction level and armature is the nominal one times a factor in [0.5, 1.5] (±50 %),
    each link mass within ±10 %; the draws are not all equal; member 0 is the plant itself."""
    members = monte_carlo_members(built, 6, seed=3)
    assert members[0].plant is built.plant
    nominal = built.plant
    ratios = []
    for m in members[1:]:
        f = m.plant.friction
        assert f is not None and f.model == "viscous+coulomb"
        np.testing.assert_array_equal(m.plant.actuator_time_constant, [0.002, 0.002])
        for level in ("viscous", "coulomb"):
            r = np.asarray(getattr(f, level)) / np.asarray(getattr(nominal.friction, level))
            assert np.all((r >= 0.5) & (r <= 1.5))
            ratios += r.tolist()
        a = np.asarray(m.plant.robot.model.armature) / np.array([0.05, 0.01])
        assert np.all((a >= 0.5) & (a <= 1.5))
        masses = np.array(m.info["plant"]["link_masses_kg"])
        base = np.array(members[0].info["plant"]["link_masses_kg"])
        assert np.all(np.abs(masses / base - 1) <= 0.1 + 1e-12)
        assert m.info["plant"]["friction"]["coulomb"] == np.asarray(f.coulomb).tolist()
    assert np.std(ratios) > 0.05                       # really drawn, not copied


def test_zero_ranges_give_the_nominal_plant(built):
    """With every range 0, a member's friction, armature and masses equal the nominal plant's
    (only the noise seed differs)."""
    u = PlantUncertainty(0.0, 0.0, 0.0, 0.0)
    nominal, member = monte_carlo_members(built, 2, seed=1, uncertainty=u)
    assert member.info["plant"] == nominal.info["plant"]
    assert member.options.sensor.seed == 2 and member.options.q0_offset == (0.0, 0.0)


@pytest.mark.parametrize("field, value, flag", [
    ("friction_pct", -5.0, "--friction-error"), ("friction_pct", math.nan, "--friction-error"),
    ("armature_pct", 150.0, "--armature-error"), ("inertia_pct", 100.0, "--inertia-error"),
    ("q0_spread", math.inf, "--q0-spread")])
def test_bad_ranges_are_refused_naming_the_flag(field, value, flag):
    with pytest.raises(ConfigError, match=flag):
        PlantUncertainty(**{field: value})


def _request(tmp_path, spec=SPEC, **kw):
    args = dict(spec=spec, trials=2, batch=2, monte_carlo=2, study_dir=tmp_path / "study")
    args.update(kw)
    return TuneRequest(**args)


def _no_simulation(monkeypatch):
    def fail(*a, **k):
        raise AssertionError("simulated")
    monkeypatch.setattr(objective, "_member_batch", fail)
    monkeypatch.setattr("oft_control.simulation.simulate_batch", fail)


def test_plant_options_it_cannot_honour_are_refused_before_simulating(tmp_path, monkeypatch):
    """Drawn inertias on MuJoCo (it compiles the URDF's), MuJoCo in continuous time (the
    engine's refusal), another arm's friction (6 joints on the two-link arm): ConfigError from
    `prepare`, naming the option, and nothing simulated."""
    _no_simulation(monkeypatch)
    mujoco = RunSpec(theta0_scale=0.0, duration=2.0, sensor=SENSOR, plant=PlantSpec("mujoco"))
    with pytest.raises(ConfigError, match="--inertia-error 10: the mujoco plant"):
        prepare(_request(tmp_path, spec=mujoco))
    continuous = RunSpec(theta0_scale=0.0, duration=2.0, plant=PlantSpec("mujoco"))
    with pytest.raises(ConfigError, match="--sample-rate"):
        prepare(_request(tmp_path, spec=continuous, uncertainty=PlantUncertainty(0.0)))
    other_arm = RunSpec(theta0_scale=0.0, duration=2.0, sensor=SENSOR, plant=PlantSpec(
        friction_terms="viscous", friction_coefficients={"viscous": [1.0] * 6}))
    with pytest.raises(ConfigError, match="6 joints; two_link has 2"):
        prepare(_request(tmp_path, spec=other_arm))
    from pathlib import Path
    urdf = Path(__file__).resolve().parents[2] / "examples/my_arm/urdf/my_arm.urdf"
    other_urdf = RunSpec(theta0_scale=0.0, duration=2.0, sensor=SENSOR,
                         plant=PlantSpec(urdf=str(urdf)))
    with pytest.raises(ConfigError, match="plant URDF .* does not fit the model two_link"):
        prepare(_request(tmp_path, spec=other_urdf))


def test_cli_refuses_a_bad_range_before_building(tmp_path, capsys):
    """`oft tune … --friction-error nan` exits 2 with the flag and the valid range."""
    code = main(["tune", "two_link", "--friction-error", "nan", "--out",
                 str(tmp_path / "p.toml"), "--no-progress"])
    assert code == 2
    err = capsys.readouterr().err
    assert "--friction-error nan" in err and "0 … 100 %" in err


def test_fingerprint_covers_the_plant_and_the_ranges(tmp_path):
    """Another plant coefficient or another range is another study."""
    base = _request(tmp_path).fingerprint()
    other_plant = RunSpec(theta0_scale=0.0, duration=2.0, sensor=SENSOR, plant=PlantSpec(
        friction_terms="viscous+coulomb",
        friction_coefficients={"viscous": [2.0, 0.2], "coulomb": [7.0, 1.8]},
        armature=(0.05, 0.01), actuator_time_constant=(0.002, 0.002)))
    assert _request(tmp_path, spec=other_plant).fingerprint() != base
    wider = _request(tmp_path, uncertainty=PlantUncertainty(friction_pct=60.0)).fingerprint()
    assert wider["uncertainty"]["friction_pct"] == 60.0 and wider != base
    assert _request(tmp_path, scheduler="tcp://x:1", workers=2).fingerprint() == base


def test_preset_records_its_plant_and_warns_on_another(caplog):
    """[tuned_for] plant equals the run's plant record (None and empty values left out): the
    same plant gives no warning, the rigid model gives one naming `plant`."""
    record = plant_record(PLANT.to_dict())
    assert record == {"engine": "pinocchio", "friction_terms": "viscous+coulomb",
                      "friction_coefficients": {"viscous": [2.0, 0.2], "coulomb": [7.0, 1.7]},
                      "armature": [0.05, 0.01], "actuator_time_constant": [0.002, 0.002]}
    preset = PresetFile("p", "adaptive_oft", {}, tuned_for={"plant": record})
    robot = build_run(SPEC).robot
    assert preset.mismatches(preset_context(SPEC, robot)) == []
    rigid = RunSpec(theta0_scale=0.0, duration=2.0, sensor=SENSOR)
    lines = preset.mismatches(preset_context(rigid, robot))
    assert len(lines) == 1 and lines[0].startswith("plant: tuned for")


def test_scheduler_gives_the_study_of_local_workers(tmp_path):
    """The same request evaluated on a distributed.LocalCluster (1 worker, in-process) and
    locally (workers = 1; local processes give the same metrics, test_tune_objective): the
    same trial values and scores, trial by trial."""
    distributed = pytest.importorskip("distributed")
    spec = RunSpec(theta0_scale=0.0, duration=1.0, sensor=SENSOR, plant=PlantSpec(
        friction_terms="viscous+coulomb", armature=(0.05, 0.01),
        friction_coefficients={"viscous": [2.0, 0.2], "coulomb": [7.0, 1.7]}))
    local = run_study(prepare(_request(tmp_path / "a", spec=spec)), progress=False)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        remote = run_study(prepare(_request(tmp_path / "b", spec=spec,
                                            scheduler=cluster.scheduler_address)),
                           progress=False)
    assert remote.scores == local.scores and remote.history == local.history


def test_mujoco_members_run_on_mujoco_with_their_drawn_friction(tmp_path):
    """On --plant mujoco (inertias not drawn), each member's candidates run on MuJoCo: the
    metrics of member m equal one `simulate_on` MuJoCo run of the same gains on m's plant, and
    the two members' drawn Coulomb levels differ (the draw reaches the engine)."""
    from oft_control.simulation.engine_run import simulate_on

    spec = RunSpec(theta0_scale=0.0, duration=0.3, sensor=SENSOR, plant=PlantSpec(
        "mujoco", friction_terms="viscous+coulomb",
        friction_coefficients={"viscous": [2.0, 0.2], "coulomb": [7.0, 1.7]}))
    task = prepare(_request(tmp_path, spec=spec, uncertainty=PlantUncertainty(inertia_pct=0.0)))
    gains = task.built.setup.oft_gains
    got = objective._member_batch(1, [gains], task.built.setup, task.members)[0]
    member = task.members[1]
    assert member.engine == "mujoco"
    assert member.info["plant"]["friction"] != task.members[0].info["plant"]["friction"]
    from oft_control.controllers import build_controller
    want = simulate_on(member.plant, build_controller("adaptive_oft", task.built.setup),
                       member.options, engine="mujoco").metrics()
    assert got["final_error_rad"] == want["final_error_rad"]
    assert got["peak_torque_cmd_Nm"] == want["peak_torque_cmd_Nm"]


def test_an_unreachable_scheduler_is_refused_before_building(tmp_path, capsys, monkeypatch):
    """`--scheduler` to a port nobody listens on: exit 2 naming the address, nothing built."""
    monkeypatch.setattr("oft_control.tuning.study.build_run",
                        lambda spec: (_ for _ in ()).throw(AssertionError("built")))
    code = main(["tune", "two_link", "--scheduler", "tcp://127.0.0.1:9", "--out",
                 str(tmp_path / "p.toml"), "--no-progress"])
    assert code == 2 and "cannot reach the Dask scheduler at 'tcp://127.0.0.1:9'" in \
        capsys.readouterr().err
