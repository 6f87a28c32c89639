"""``oft robots``: list the robots `load_robot` accepts by name."""

from __future__ import annotations

from ..errors import OftError


def add_parser(sub) -> None:
    """``oft robots``: list the robots `load_robot` accepts by name."""
    p = sub.add_parser("robots", help="list the loadable robots",
                       description="List the bundled and example-robot-data arms (a URDF path "
                                   "is accepted as well).")
    p.add_argument("--load", action="store_true",
                   help="load each one and show its joints and torque limits (slower)")
    p.set_defaults(func=cmd_robots)


def cmd_robots(args) -> int:
    """Run ``oft robots``."""
    from ..model.catalog import available_robots, load_robot

    entries = available_robots()
    width = max(len(e.name) for e in entries)
    for e in entries:
        line = f"{e.name:<{width}}  {e.source:<18}  {e.detail}"
        if args.load:
            try:
                r = load_robot(e.name)
                line += f"  [{r.nv} joints, limits {', '.join(f'{x:g}' for x in r.effort_limit)} N·m]"
            except OftError as exc:
                line += f"  [not loadable: {exc}]"
        print(line)
    print("Floating-base models of example-robot-data are refused; any fixed-base URDF file "
          "can be given as a path.")
    return 0

