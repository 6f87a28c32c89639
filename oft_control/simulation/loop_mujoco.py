"""The sampled-data closed loop on the MuJoCo plant (docs/theory.md §7): the stepping-engine
loop of `loop_stepping` with `mujoco_plant.MujocoPlant` as the engine (``engines.ENGINES``)."""

from __future__ import annotations

from ..controllers.base import Controller
from ..model.engines import MUJOCO, engine_named
from ..model.robot import Robot
from ..regressor.base import Regressor
from ..results.sim_result import SimResult
from .loop_stepping import SteppingLoop, simulate_stepping
from .mujoco_plant import build_plant
from .options import SimulationOptions
from .plant import PinocchioPlant, as_plant

MujocoLoop = SteppingLoop
"""The loop of `simulate_mujoco` (the stepping-engine loop)."""



def simulate_mujoco(robot: Robot | PinocchioPlant, controller: Controller,
                    options: SimulationOptions | None = None, *, viscous=None, coulomb=None,
                    armature=None, regressor: Regressor | None = None,
                    config: dict | None = None, on_step=None) -> SimResult:
    """Run the sampled-data closed loop on MuJoCo and return the logged `SimResult`.

    Args:
        robot: the arm (URDF, locked joints, effort limits τ_max in N·m for the saturation),
            or a `PinocchioPlant` whose viscous + Coulomb friction and armature MuJoCo takes.
        controller: an output-feedback controller, or an `OracleController` (true v held).
        options: as for `simulate`; the sensor must be sampled; MuJoCo's timestep is the RK4
            step h = T_s/m of `SimulationOptions.effective_dt`.
        viscous, coulomb, armature: f_v (N·m·s/rad), f_c (N·m), J_m (kg·m²) per joint, in
            place of the plant's own (see `mujoco_plant.MujocoPlant`).
        regressor, config, on_step: as for `simulate`.
    """
    build = None
    if viscous is not None or coulomb is not None or armature is not None:
        def build(plant, dt):
            return build_plant(plant, dt, viscous=viscous, coulomb=coulomb, armature=armature)
    return simulate_stepping(as_plant(robot), controller, engine_named(MUJOCO), options,
                             build=build, regressor=regressor, config=config, on_step=on_step)
