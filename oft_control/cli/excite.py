"""``oft excite ROBOT``: an exciting trajectory for identification (a finite Fourier series
within the position, velocity and torque limits, minimising the regressor's condition
number), written as a trajectory CSV ``t,q_<joint>,…``."""

from __future__ import annotations

import time
from pathlib import Path

from .args import float_list, non_negative_int, positive_float, positive_int


def add_parser(sub) -> None:
    """The ``oft excite`` subcommand."""
    p = sub.add_parser("excite", help="design an exciting trajectory for oft identify",
                       description=__doc__.splitlines()[0] + " " + " ".join(
                           __doc__.splitlines()[1:]).strip())
    p.add_argument("robot", metavar="ROBOT_OR_URDF", help="catalogue name or URDF path")
    p.add_argument("--torque-limit", type=float_list, default=None, metavar="T1,T2,…",
                   help="τ_max per joint, N·m (default: the URDF's effort limits)")
    p.add_argument("--out", type=Path, default=None, metavar="FILE.csv",
                   help="trajectory CSV to write, a new file (default excite_<robot>.csv)")
    p.add_argument("--period", type=positive_float, default=10.0, metavar="S",
                   help="period of the series, s (default 10: base frequency 0.1 Hz)")
    p.add_argument("--harmonics", type=positive_int, default=5, metavar="H",
                   help="harmonics per joint, ≥ 2 (default 5)")
    p.add_argument("--duration", type=positive_float, default=20.0, metavar="S",
                   help="length written, s (default 20)")
    p.add_argument("--rate", type=positive_float, default=1000.0, metavar="HZ",
                   help="samples per second written (default 1000)")
    p.add_argument("--margin", type=positive_float, default=0.1, metavar="RAD",
                   help="distance kept from the position limits, rad (default 0.1)")
    p.add_argument("--velocity-fraction", type=positive_float, default=0.8, metavar="F",
                   help="fraction of the URDF velocity limits allowed (default 0.8)")
    p.add_argument("--torque-fraction", type=positive_float, default=0.8, metavar="F",
                   help="fraction of the effort limits allowed to the rigid-body torque "
                        "(default 0.8)")
    p.add_argument("--iterations", type=positive_int, default=60, metavar="N",
                   help="SLSQP iterations per start (default 60)")
    p.add_argument("--starts", type=positive_int, default=1, metavar="N",
                   help="random starts, the best is kept (default 1)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed of the starts")
    p.set_defaults(func=cmd_excite)


def cmd_excite(args) -> int:
    """Run ``oft excite``."""
    from ..errors import ConfigError
    from ..identification.excitation import design_excitation
    from ..identification.fourier import write_trajectory_csv
    from ..model.catalog import load_robot

    for flag, value in (("--velocity-fraction", args.velocity_fraction),
                        ("--torque-fraction", args.torque_fraction)):
        if value > 1:
            raise ConfigError(f"{flag} {value} must be ≤ 1 (a fraction of the URDF's limits)",
                              where=flag, value=value, valid=(0, 1))
    start = time.perf_counter()
    robot = load_robot(args.robot, effort_limit=args.torque_limit)
    label = Path(args.robot).stem if args.robot.endswith(".urdf") else args.robot
    out = args.out or Path(f"excite_{label}.csv")
    if out.exists():
        raise ConfigError(f"{out} exists; oft excite writes a new file only", where="--out",
                          value=str(out))
    design = design_excitation(robot, period=args.period, harmonics=args.harmonics,
                               margin=args.margin, velocity_fraction=args.velocity_fraction,
                               torque_fraction=args.torque_fraction,
                               max_iterations=args.iterations, starts=args.starts,
                               seed=args.seed, duration=args.duration)
    write_trajectory_csv(out, design.trajectory, robot.joint_names, args.duration, args.rate)
    rows = [("robot", robot.name),
            ("trajectory", f"Fourier series, period {args.period:g} s, {args.harmonics} "
                           f"harmonics per joint, at rest at t = 0, q(0) = home"),
            ("condition number", f"{design.condition_number:.4g} (home trajectory: "
                                 f"{design.home_condition_number:.4g}; base parameters + "
                                 f"viscous + Coulomb columns over {args.duration:g} s)"),
            ("closest limit", f"{100 * design.constraint_margin:.2f} % of its range or limit "
                              f"left"),
            ("optimizer", f"SLSQP, {design.iterations} iterations ({design.message})"),
            ("wall time", f"{time.perf_counter() - start:.2f} s"),
            ("written", f"{out} (t,q_<joint>,… at {args.rate:g} Hz, {args.duration:g} s)")]
    width = max(len(k) for k, _ in rows)
    print("\n".join(f"{k:<{width}}  {v}" for k, v in rows))
    return 0
