"""The sampled-data closed loop on the MuJoCo plant (docs/theory.md §7): the numpy loop's
steps (`loop_numpy.NumpyLoop`: sensor, control, metrics and log, divergence) with MuJoCo in
place of our RK4 over ``pin.aba``.

At each sample instant the sensor is read and τ_j computed and held exactly as in the numpy
loop's sampled-data mode; sat(τ_j) goes to MuJoCo's ``qfrc_applied`` for the m MuJoCo steps
(RK4, timestep h = T_s/m) of the period, and the controller state z is integrated by one RK4
step of h per MuJoCo step with the reading (and, with ``hold_reference``, the reference) held —
the same arithmetic as the numpy loop, so on a frictionless plant the two engines differ only
by the rounding of their forward dynamics. Continuous-time feedback is not possible here:
MuJoCo's RK4 stages are internal to ``mj_step``.
"""

from __future__ import annotations

import logging

import numpy as np

from ..controllers.base import Controller
from ..errors import ConfigError
from ..regressor.base import Regressor
from ..results.sim_result import SimResult
from ..model.robot import Robot
from . import kernels
from .loop_numpy import NumpyLoop, State
from .mujoco_plant import MujocoPlant
from .options import SimulationOptions
from .plan import check_compatible, initial_conditions, make_plan, new_raw
from .plant import PinocchioPlant, as_plant
from .run import build_result, controller_function, post_sample_function, reference_rows
from .sensor import MeasurementNoise

log = logging.getLogger(__name__)


class MujocoLoop(NumpyLoop):
    """`NumpyLoop` whose plant step is ``mj_step`` of a `MujocoPlant`."""

    def __init__(self, plan, ctrl, plant: MujocoPlant, raw, noise=None, post_sample=None):
        super().__init__(plan, ctrl, None, raw, noise=noise, post_sample=post_sample)
        if plan.per_sample < 1:
            raise ConfigError("the MuJoCo loop needs a sampled-data plan (steps per sample ≥ 1)")
        if abs(plant.dt - plan.h) > 1e-15 * max(1.0, plan.h):
            raise ConfigError(f"MuJoCo timestep {plant.dt} s differs from the plan's step "
                              f"{plan.h} s")
        self.plant = plant

    def start(self, s: State) -> None:
        """Prepare the delay line and put MuJoCo in the initial state."""
        super().start(s)
        self.plant.reset(s.q, s.v)

    def derivatives(self, s: State, sat, zd):
        """Only ż is needed: MuJoCo integrates the plant."""
        return None, None, zd, None

    def rk4_step(self, k: int, s: State, first) -> State:
        """z by one RK4 step with the inputs held; (q, v) by one ``mj_step`` with sat(τ) held."""
        h, zd1 = self.h, first[2]
        qm, vm, _, sat = self.held
        ctrl = self.ctrl
        zd2 = ctrl(self.grid_index(k, 1), qm, vm, s.z + 0.5 * h * zd1)[1]
        zd3 = ctrl(self.grid_index(k, 2), qm, vm, s.z + 0.5 * h * zd2)[1]
        zd4 = ctrl(self.grid_index(k, 3), qm, vm, s.z + h * zd3)[1]
        z = s.z + (h / 6) * (zd1 + 2 * zd2 + 2 * zd3 + zd4)
        self.plant.step(sat)
        q, v = self.plant.state()                 # fresh arrays (index-array reads)
        return State(q, v, z, None)


def simulate_mujoco(robot: Robot | PinocchioPlant, controller: Controller,
                    options: SimulationOptions | None = None, *, viscous=None, coulomb=None,
                    armature=None, regressor: Regressor | None = None,
                    config: dict | None = None) -> SimResult:
    """Run the sampled-data closed loop on MuJoCo and return the logged `SimResult`.

    Args:
        robot: the arm (URDF, locked joints, effort limits τ_max in N·m for the saturation),
            or a `PinocchioPlant` whose viscous + Coulomb friction and armature MuJoCo takes.
        controller: an output-feedback controller, or an `OracleController` (true v held).
        options: as for `simulate`; the sensor must be sampled; MuJoCo's timestep is the RK4
            step h = T_s/m of `SimulationOptions.effective_dt`.
        viscous, coulomb, armature: f_v (N·m·s/rad), f_c (N·m), J_m (kg·m²) per joint, when
            `robot` is a `Robot` (see `MujocoPlant`).
        regressor, config: as for `simulate`.
    """
    plant_desc = as_plant(robot)
    robot = plant_desc.robot
    if plant_desc.friction is not None:
        viscous, coulomb = _viscous_coulomb(plant_desc.friction)
    if plant_desc.has_lag:
        raise ConfigError("the MuJoCo plant has no actuator lag; use engine 'pinocchio' for "
                          "actuator_time_constant")
    options = (options or SimulationOptions()).validated(robot.nv)
    check_compatible(robot, controller)
    if options.sensor.is_continuous:
        raise ConfigError("the MuJoCo loop is a sampled-data loop: options.sensor must have "
                          "sample_rate_hz set (e.g. SensorModel(sample_rate_hz=1000.0) with "
                          "dt = 1e-3 s); continuous-time feedback is not possible on MuJoCo")
    compiled = options.backend != "numpy" and not kernels.unsupported([controller])
    if options.backend == "numba" and not compiled:
        raise ConfigError(f"backend 'numba' is not available on the MuJoCo plant: "
                          f"{kernels.unsupported([controller])}; use backend 'auto' or 'numpy'")
    plan = make_plan(robot, controller, options)
    plant = MujocoPlant(robot, plan.h, viscous=viscous, coulomb=coulomb, armature=armature)
    q, v, z = initial_conditions(plan, [controller], [options])
    if compiled:
        raw = kernels.integrate_external(plan, controller, plant, q, v, z, options.sensor.seed,
                                         new_raw(plan, 1))
    else:
        rows = reference_rows(plan.ref)
        loop = MujocoLoop(plan, controller_function(controller, rows), plant,
                          new_raw(plan, 1), noise=MeasurementNoise(options.sensor, plan.n),
                          post_sample=post_sample_function(controller, rows))
        raw = loop.run(State(q[0], v[0], z[0], None))
    result = build_result(plan, raw, 0, plant_desc, controller, options, regressor, config)
    result.config["plant"] = {**result.config["plant"], **plant.config()}
    return result


def _viscous_coulomb(friction):
    """(f_v, f_c) of a friction model MuJoCo can represent (viscous damping + frictionloss).

    MuJoCo's Coulomb friction is its frictionloss soft constraint, so the model's smoothing ε
    is not used (`build_run` warns when a user sets one for this engine)."""
    bad = [t for t in friction.terms if t not in ("viscous", "coulomb")]
    if bad:
        raise ConfigError(f"friction terms {bad} cannot be represented on the MuJoCo plant "
                          f"(it has viscous damping and Coulomb frictionloss only); valid: "
                          f"'viscous', 'coulomb' (or use engine 'pinocchio')",
                          value=friction.model, valid=["viscous", "coulomb"])
    n = friction.num_joints
    zero = np.zeros(n)
    return (zero if friction.viscous is None else np.asarray(friction.viscous, float),
            zero if friction.coulomb is None else np.asarray(friction.coulomb, float))
