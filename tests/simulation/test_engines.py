"""The plant-engine registry (`model.engines`): a third engine goes through the same path as
MuJoCo (one factory and one registry line), and refusals name the option to change."""

import numpy as np
import pinocchio as pin
import pytest

from oft_control.errors import ConfigError
from oft_control.experiments.run_spec import RunSpec, run
from oft_control.model import engines
from oft_control.model.engines import ENGINES, Engine, engine_named, register_engine
from oft_control.model.plant_spec import PlantSpec
from oft_control.simulation import SensorModel

SAMPLED = SensorModel(sample_rate_hz=1000.0)


class RK4AbaStepper:
    """A small third engine: classical RK4 over pin.aba with the torque held over the step,
    minus the plant's friction — the arithmetic of the simulator's own sampled loop."""

    def __init__(self, plant, dt):
        self.plant, self.dt = plant, dt
        self.model, self.data = plant.robot.model, plant.robot.model.createData()

    def _accel(self, q, v, tau):
        if self.plant.friction is not None:
            tau = tau - self.plant.friction.torque(v)
        return pin.aba(self.model, self.data, q, v, tau)

    def reset(self, q, v):
        self.q, self.v = np.array(q, float), np.array(v, float)

    def step(self, tau):
        h, q, v = self.dt, self.q, self.v
        a1 = self._accel(q, v, tau)
        a2 = self._accel(q + 0.5 * h * v, v + 0.5 * h * a1, tau)
        a3 = self._accel(q + 0.5 * h * (v + 0.5 * h * a1), v + 0.5 * h * a2, tau)
        a4 = self._accel(q + h * (v + 0.5 * h * a2), v + h * a3, tau)
        v2, v3, v4 = v + 0.5 * h * a1, v + 0.5 * h * a2, v + h * a3
        self.q = q + (h / 6) * (v + 2 * v2 + 2 * v3 + v4)
        self.v = v + (h / 6) * (a1 + 2 * a2 + 2 * a3 + a4)

    def state(self):
        return self.q.copy(), self.v.copy()

    def config(self):
        return {"stepper": "rk4_aba"}


def build_rk4_aba(plant, dt):
    return RK4AbaStepper(plant, dt)


@pytest.fixture
def rk4_engine():
    register_engine(Engine("rk4_aba", "test double: RK4 over pin.aba, stepping",
                           factory=f"{__name__}:build_rk4_aba"))
    yield "rk4_aba"
    del ENGINES["rk4_aba"]


def test_a_third_engine_runs_through_the_run_path(rk4_engine):
    """2 s of the two-link arm sampled at 1 kHz with CICESE friction: the stepping test engine
    reproduces the built-in Pinocchio engine to ≤ 1e-9 rad (they share the arithmetic, not the
    code path), and the result records the engine's own config."""
    friction = PlantSpec(friction="cicese_two_link")
    ours = run(RunSpec(duration=2.0, sensor=SAMPLED, plant=friction))
    other = run(RunSpec(duration=2.0, sensor=SAMPLED,
                        plant=PlantSpec(engine=rk4_engine, friction="cicese_two_link")))
    assert ours.status == other.status == "ok"
    assert np.abs(other.q - ours.q).max() <= 1e-9
    assert other.config["plant"]["stepper"] == "rk4_aba"


def test_the_cli_choices_come_from_the_registry(rk4_engine):
    """`oft run --plant` offers exactly the registered engines."""
    from oft_control.cli import build_parser
    parser = build_parser()
    run_parser = next(a for a in parser._actions if a.dest == "command").choices["run"]
    plant = next(a for a in run_parser._actions if a.dest == "plant")
    assert plant.choices == list(ENGINES) and "rk4_aba" in plant.choices


@pytest.mark.parametrize("spec, fragment", [
    (RunSpec(duration=0.1, plant=PlantSpec(engine="mujoco")), "--sample-rate"),
    (RunSpec(duration=0.1, sensor=SAMPLED,
             plant=PlantSpec(engine="mujoco", actuator_time_constant=(0.01, 0.01))),
     "drop --actuator-lag"),
    (RunSpec(duration=0.1, sensor=SAMPLED, plant=PlantSpec(
        engine="mujoco", friction_terms="sigmoid", friction_coefficients={
            "sigmoid_amplitude": 1.0, "sigmoid_slope": 5.0, "sigmoid_offset": 0.0})),
     "cannot be represented on the mujoco plant"),
])
def test_what_an_engine_cannot_run_is_refused_before_simulating(spec, fragment):
    """A stepping engine without a sampled sensor, with a lag or a term it lacks: one message
    naming the option to change, raised by the run builder (no simulation starts)."""
    with pytest.raises(ConfigError, match=fragment):
        run(spec)


def test_unknown_engines_and_bad_entries_are_refused():
    with pytest.raises(ConfigError, match=r"valid: \['pinocchio', 'mujoco'"):
        engine_named("drake")
    with pytest.raises(ConfigError, match="needs factory"):
        Engine("half", "no factory")
    with pytest.raises(ConfigError, match="kind 'magic'"):
        Engine("odd", "", kind="magic")
    assert engines.DEFAULT_ENGINE in ENGINES


def test_an_integrated_engine_has_no_plant_factory():
    """plant_factory of the integrated pinocchio engine (factory None): a ConfigError naming
    the engine, not an AttributeError on None."""
    from oft_control.simulation.loop_stepping import plant_factory
    with pytest.raises(ConfigError, match="engine 'pinocchio' has no factory"):
        plant_factory(engine_named("pinocchio"))
