"""The sampled-data closed loop on a *stepping* plant engine (`model.engines`: an engine that
advances the plant itself, e.g. MuJoCo): the numpy loop's steps (`loop_numpy.NumpyLoop`:
sensor, control, metrics and log, divergence) with the engine's ``step`` in place of our RK4
over ``pin.aba``, or the compiled law with the engine stepping (`kernels.integrate_external`).

At each sample instant the sensor is read and τ_j computed and held exactly as in the numpy
loop's sampled-data mode; sat(τ_j) goes to the engine for the m steps (timestep h = T_s/m) of
the period, and the controller state z is integrated by one RK4 step of h per engine step with
the reading (and, with ``hold_reference``, the reference) held — the same arithmetic as the
numpy loop, so on a frictionless plant two engines differ only by the rounding of their forward
dynamics. Continuous-time feedback is not possible here: the engine's stages are its own.
"""

from __future__ import annotations

import importlib
import logging

from ..controllers.base import Controller
from ..errors import ConfigError
from ..model.engines import Engine
from ..regressor.base import Regressor
from ..results.sim_result import SimResult
from . import kernels
from .loop_numpy import NumpyLoop, State
from .options import SimulationOptions
from .plan import check_compatible, initial_conditions, make_plan, new_raw
from .plant import PinocchioPlant
from .run import (
    _num_parameters,
    build_result,
    controller_function,
    post_sample_function,
    reference_rows,
)
from .sensor import MeasurementNoise

log = logging.getLogger(__name__)


class SteppingLoop(NumpyLoop):
    """`NumpyLoop` whose plant step is the stepping plant's ``step``."""

    def __init__(self, plan, ctrl, plant, raw, noise=None, post_sample=None, on_step=None):
        super().__init__(plan, ctrl, None, raw, noise=noise, post_sample=post_sample,
                         on_step=on_step)
        if plan.per_sample < 1:
            raise ConfigError("a stepping engine needs a sampled-data plan (steps per sample ≥ 1)")
        self.plant = plant

    def start(self, s: State) -> None:
        """Prepare the delay line and put the engine in the initial state."""
        super().start(s)
        self.plant.reset(s.q, s.v)

    def derivatives(self, s: State, sat, zd):
        """Only ż is needed: the engine integrates the plant."""
        return None, None, zd, None

    def rk4_step(self, k: int, s: State, first) -> State:
        """z by one RK4 step with the inputs held; (q, v) by one engine step with sat(τ) held."""
        h, zd1 = self.h, first[2]
        assert self.held, "the sample instant of this step sets the held sample"
        qm, vm, _, sat = self.held
        ctrl = self.ctrl
        zd2 = ctrl(self.grid_index(k, 1), qm, vm, s.z + 0.5 * h * zd1)[1]
        zd3 = ctrl(self.grid_index(k, 2), qm, vm, s.z + 0.5 * h * zd2)[1]
        zd4 = ctrl(self.grid_index(k, 3), qm, vm, s.z + h * zd3)[1]
        z = s.z + (h / 6) * (zd1 + 2 * zd2 + 2 * zd3 + zd4)
        self.plant.step(sat)
        q, v = self.plant.state()                 # fresh arrays
        return State(q, v, z, None)


def plant_refusal(engine: Engine, plant: PinocchioPlant, options: SimulationOptions) -> str:
    """Why `engine` cannot run this plant with this sensor ('' when it can; `Engine.refusal`)."""
    return engine.refusal(
        friction_terms=plant.friction.terms if plant.friction is not None else (),
        actuator_lag=plant.has_lag, sampled=not options.sensor.is_continuous)


def plant_factory(engine: Engine):
    """The engine's ``build(plant, dt)`` (imported from `Engine.factory` on first use)."""
    if engine.factory is None:
        raise ConfigError(f"engine {engine.name!r} has no factory: it is not a stepping engine",
                          value=engine.name)
    module, _, name = engine.factory.partition(":")
    try:
        return getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f"engine {engine.name!r}: cannot load its factory "
                          f"{engine.factory!r}: {exc}", value=engine.factory) from None


def simulate_stepping(plant: PinocchioPlant, controller: Controller, engine: Engine,
                      options: SimulationOptions | None = None, *, build=None,
                      regressor: Regressor | None = None, config: dict | None = None,
                      on_step=None) -> SimResult:
    """Run the sampled-data closed loop on a stepping engine's plant.

    Args:
        plant: what the arm really is (robot, friction, armature, lag); the engine builds its
            own plant from it (`model.engines`).
        controller: an output-feedback controller, or an `OracleController` (true v held).
        engine: a stepping `Engine`.
        options: as for `simulate`; the sensor must be sampled; the engine's timestep is the
            step h = T_s/m of `SimulationOptions.effective_dt`.
        build: ``build(plant, dt)`` in place of the engine's factory (e.g. with other friction).
        regressor, config, on_step: as for `simulate`.
    """
    robot = plant.robot
    options = (options or SimulationOptions()).validated(robot.nv)
    why = plant_refusal(engine, plant, options)
    if why:
        raise ConfigError(why)
    check_compatible(robot, controller)
    options.check_memory(robot.nv, controller.state_size, _num_parameters(controller))
    compiled = options.backend != "numpy" and not kernels.unsupported([controller])
    if options.backend == "numba" and not compiled:
        raise ConfigError(f"backend 'numba' is not available on the {engine.name} plant: "
                          f"{kernels.unsupported([controller])}; use backend 'auto' or 'numpy'")
    plan = make_plan(robot, controller, options)
    stepper = (build or plant_factory(engine))(plant, plan.h)
    q, v, z = initial_conditions(plan, [controller], [options])
    if compiled:
        raw = kernels.integrate_external(plan, controller, stepper, q, v, z, options.sensor.seed,
                                         new_raw(plan, 1), on_step=on_step)
    else:
        rows = reference_rows(plan.ref)
        loop = SteppingLoop(plan, controller_function(controller, rows), stepper,
                            new_raw(plan, 1), noise=MeasurementNoise(options.sensor, plan.n),
                            post_sample=post_sample_function(controller, rows),
                            on_step=on_step)
        raw = loop.run(State(q[0], v[0], z[0], None))
    result = build_result(plan, raw, 0, plant, controller, options, regressor, config)
    result.config["plant"] = {**result.config["plant"], **stepper.config()}
    return result
