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
