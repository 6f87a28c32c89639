"""One entry point for a run on any registered plant engine (`model.engines`): the integrated
engine runs `run.simulate`, a stepping engine `loop_stepping.simulate_stepping`."""

from __future__ import annotations

from ..controllers.base import Controller
from ..errors import ConfigError
from ..model.engines import DEFAULT_ENGINE, engine_named
from ..regressor.base import Regressor
from ..results.sim_result import SimResult
from .loop_stepping import plant_refusal, simulate_stepping
from .options import SimulationOptions
from .plant import PinocchioPlant
from .run import simulate


def check_engine(engine: str, plant: PinocchioPlant, options: SimulationOptions) -> None:
    """`ConfigError` naming the option to change when `engine` cannot run this plant with this
    sensor (call it before anything is simulated)."""
    why = plant_refusal(engine_named(engine), plant, options)
    if why:
        raise ConfigError(why, value=engine)


def simulate_on(plant: PinocchioPlant, controller: Controller,
                options: SimulationOptions | None = None, *, engine: str = DEFAULT_ENGINE,
                regressor: Regressor | None = None, config: dict | None = None,
                on_step=None) -> SimResult:
    """Simulate the closed loop on the plant engine called `engine` (its `Engine.kind` picks
    the loop); arguments as for `simulate`."""
    entry = engine_named(engine)
    if entry.kind == "integrated":
        return simulate(plant, controller, options, regressor, config=config, on_step=on_step)
    return simulate_stepping(plant, controller, entry, options, regressor=regressor,
                             config=config, on_step=on_step)
