"""``oft check``: integrity checks of a model, with figures and pass/fail."""

from __future__ import annotations

from .args import float_list, positive_int


def add_parser(sub) -> None:
    """``oft check``: integrity checks of a model, with figures and pass/fail."""
    p = sub.add_parser("check", help="check a robot model (dynamics identities, base parameters)",
                       description="Load a robot without the load-time checks and report every "
                                   "integrity check with its figure; exit status 1 on failure.")
    p.add_argument("robot", metavar="ROBOT_OR_URDF", help="robot name or .urdf path")
    p.add_argument("--torque-limit", type=float_list, default=None, metavar="T1,T2,…",
                   help="torque limits, N·m, one per joint (needed when the URDF has none)")
    p.add_argument("--samples", type=positive_int, default=20,
                   help="random states per identity check (1 … 10000, default 20)")
    p.set_defaults(func=cmd_check)


def cmd_check(args) -> int:
    """Run ``oft check``."""
    from ..diagnostics import check_robot
    from ..model.catalog import load_robot

    robot = load_robot(args.robot, effort_limit=args.torque_limit, check=False)
    report = check_robot(robot, samples=args.samples)
    print(report.format())
    return 0 if report.passed else 1

