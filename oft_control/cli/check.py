"""``oft check``: integrity checks of a model, with figures and pass/fail."""

from __future__ import annotations

from .args import add_robot_arguments, positive_int, robot_options


def add_parser(sub) -> None:
    """``oft check``: integrity checks of a model, with figures and pass/fail."""
    p = sub.add_parser("check", help="check a robot model (dynamics identities, base parameters)",
                       description="Load a robot without the load-time checks and report every "
                                   "integrity check with its figure; exit status 1 on failure.")
    p.add_argument("robot", metavar="ROBOT_OR_URDF", help="robot name or .urdf path")
    add_robot_arguments(p)
    p.add_argument("--samples", type=positive_int, default=20,
                   help="random states per identity check (1 … 10000, default 20)")
    p.set_defaults(func=cmd_check)


def cmd_check(args) -> int:
    """Run ``oft check``."""
    from ..diagnostics import check_robot
    from ..model.catalog import load_robot

    robot = load_robot(args.robot, effort_limit=args.torque_limit, check=False,
                       **robot_options(args))
    report = check_robot(robot, samples=args.samples)
    print(report.format())
    return 0 if report.passed else 1

