"""The plant rows: the cost of joint friction on the Pinocchio plant and the MuJoCo plant's
real-time factor at 1 kHz."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..simulation import simulate
from .command import _command_cells, bench_command
from .single import _median


def bench_plants(robots=("two_link", "ur5", "panda"), duration: float = 20.0,
                 reps: int = 3, command: bool = False) -> list[dict]:
    """Plant rows: per arm, the compiled loop's wall time without and with joint friction on
    the Pinocchio plant (medians of `reps`), and the MuJoCo plant's loop at 1 kHz."""
    from ..experiments.run_spec import RunSpec, build_run
    from ..model.friction import JointFriction
    from ..simulation import PinocchioPlant, SensorModel
    from ..simulation.loop_mujoco import simulate_mujoco

    rows = []
    for name in robots:
        built = build_run(RunSpec(robot=name, duration=duration))
        n = built.robot.nv
        friction = JointFriction("viscous+coulomb", viscous=np.full(n, 0.1),
                                 coulomb=np.full(n, 0.5), smoothing=0.01)
        times = {}
        for label, plant in (("rigid", built.robot),
                             ("friction", PinocchioPlant(built.robot, friction=friction))):
            simulate(plant, built.controller, replace(built.options, duration=0.01))
            times[label] = _median([simulate(plant, built.controller, built.options).wall_time_s
                                    for _ in range(reps)])
        sampled = replace(built.options, sensor=SensorModel(sample_rate_hz=1000.0))
        simulate_mujoco(built.robot, built.controller, replace(sampled, duration=0.01))
        mj = _median([simulate_mujoco(built.robot, built.controller, sampled).wall_time_s
                      for _ in range(reps)])
        rows.append({"robot": name, "rigid_loop_s": times["rigid"],
                     "friction_loop_s": times["friction"],
                     "friction_cost": times["friction"] / times["rigid"] - 1.0,
                     "mujoco_loop_s": mj, "mujoco_rtf": duration / mj, "duration_s": duration,
                     "mujoco_command": bench_command(name, duration, reps, _mujoco_engine())
                     if command else None})
    return rows


def _mujoco_engine() -> str:
    """The ``--plant`` name of the engine `simulation.mujoco_plant` builds (from the registry)."""
    from ..model.engines import ENGINES
    from ..simulation import mujoco_plant

    return next(e.name for e in ENGINES.values()
                if e.factory and e.factory.split(":")[0] == mujoco_plant.__name__)


def format_plants(rows: list[dict]) -> str:
    """The plant rows as Markdown."""
    out = ["| robot | loop, rigid Pinocchio plant (s) | loop, with friction (s) | friction cost "
           "| loop, MuJoCo plant at 1 kHz (s) | MuJoCo real-time factor "
           "| whole `oft run --plant mujoco --sample-rate 1000 --no-plots`: wall (s), CPU (s), "
           "real-time factor "
           "| its stages: start-up + imports, build, simulation, saving (s) |",
           "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['robot']} | {r['rigid_loop_s']:.3f} | {r['friction_loop_s']:.3f} | "
                   f"{100 * r['friction_cost']:+.0f} % | {r['mujoco_loop_s']:.3f} | "
                   f"{r['mujoco_rtf']:.0f}× | {_command_cells(r.get('mujoco_command'))} |")
    return "\n".join(out)
